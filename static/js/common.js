/* Shared helpers of the participant pages: the page's JSON data and calls to the JSON API
   with the session cookie. */
(function (global) {
  "use strict";
  /** The JSON of a <script type="application/json" id="..."> block. */
  function data(id) {
    var e = document.getElementById(id);
    return e ? JSON.parse(e.textContent) : null;
  }
  /** Calls the API; resolves {ok, status, body}; rejects only when the network failed. */
  function api(method, path, body) {
    var init = { method: method, credentials: "same-origin", headers: { "Accept": "application/json" } };
    if (body !== undefined) {
      init.headers["Content-Type"] = "application/json";
      init.body = JSON.stringify(body);
    }
    return fetch(path, init).then(function (r) {
      return r.text().then(function (t) {
        var b = null;
        try { b = t ? JSON.parse(t) : null; } catch (e) { b = null; }
        return { ok: r.ok, status: r.status, body: b };
      });
    });
  }
  function errorCode(res) { return res && res.body && res.body.error ? res.body.error.code : null; }
  function errorMessage(res) {
    return res && res.body && res.body.error ? res.body.error.message : "The server did not answer as expected (" + (res ? res.status : "no answer") + ").";
  }
  global.Coteach = { data: data, api: api, errorCode: errorCode, errorMessage: errorMessage };
})(window);
