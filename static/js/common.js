/* Shared helpers of the participant pages: the page's JSON data and calls to the JSON API
   with the session cookie. */

/** The JSON of a <script type="application/json" id="..."> block. */
export function data(id) {
  const e = document.getElementById(id);
  return e ? JSON.parse(e.textContent) : null;
}

/** Calls the API; resolves {ok, status, body}; rejects only when the network failed. */
export function api(method, path, body) {
  const init = { method: method, credentials: "same-origin", headers: { "Accept": "application/json" } };
  if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  return fetch(path, init).then((r) => r.text().then((t) => {
    let b = null;
    try { b = t ? JSON.parse(t) : null; } catch (e) { b = null; }
    return { ok: r.ok, status: r.status, body: b };
  }));
}

export function errorCode(res) { return res && res.body && res.body.error ? res.body.error.code : null; }
export function errorMessage(res) {
  return res && res.body && res.body.error ? res.body.error.message : "The server did not answer as expected (" + (res ? res.status : "no answer") + ").";
}
