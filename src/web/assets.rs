//! The static files (`static/`), carried inside the binary so that a copied or installed
//! `coteach` serves its scripts and styles from any folder. A test checks that the list
//! below is every file under `static/`.

use axum::extract::Path;
use axum::http::{HeaderMap, HeaderValue, StatusCode, Uri, header};
use axum::response::{IntoResponse, Response};

macro_rules! embedded {
    ($($path:literal),* $(,)?) => {
        &[$(($path, include_bytes!(concat!("../../static/", $path)))),*]
    };
}

/// Every file under `static/`, by its path there, in byte order of the path.
static FILES: &[(&str, &[u8])] = embedded![
    "admin-dashboard.js",
    "admin.css",
    "admin.js",
    "css/site.css",
    "img/figures.svg",
    "img/icon.svg",
    "js/common.js",
    "js/complete.js",
    "js/consent.js",
    "js/game.js",
    "js/player.js",
    "js/survey.js",
    "js/table.js",
    "js/teaching.js",
    "js/words.js",
];

/// A static file's bytes, by its path under `static/`.
pub fn file(path: &str) -> Option<&'static [u8]> {
    FILES.iter().find(|(p, _)| *p == path).map(|(_, b)| *b)
}

/// `v-` and the first 12 hex digits of a SHA-256 over every static file (names and bytes):
/// a new release of any asset gives every asset new URLs.
pub fn asset_version() -> &'static str {
    static V: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    V.get_or_init(|| {
        use sha2::{Digest, Sha256};
        let mut h = Sha256::new();
        for (path, bytes) in FILES {
            h.update(path.as_bytes());
            h.update(bytes);
        }
        format!("v-{}", &hex::encode(h.finalize())[..12])
    })
}

/// The URL of a static file (`"js/game.js"`) at this release's version.
pub fn asset(path: &str) -> String {
    format!("/static/{path}?v={}", asset_version())
}

fn content_type(path: &str) -> &'static str {
    match path.rsplit_once('.').map(|(_, e)| e) {
        Some("js") => "text/javascript; charset=utf-8",
        Some("css") => "text/css; charset=utf-8",
        Some("svg") => "image/svg+xml",
        _ => "application/octet-stream",
    }
}

fn versioned(uri: &Uri) -> bool {
    uri.query().is_some_and(|q| q.split('&').any(|kv| kv.strip_prefix("v=") == Some(asset_version())))
}

/// `GET /static/{*path}`. At this release's `?v=` the content never changes, so browsers keep
/// it for a year; any other URL (an old link, a module's relative import) is revalidated
/// with the release's ETag and answered 304 when it is still the same. Scripts asked for at
/// the version get `?v=` on their relative imports, so the whole module graph is cached once.
pub async fn serve(Path(path): Path<String>, uri: Uri, headers: HeaderMap) -> Response {
    let Some(bytes) = file(&path) else { return StatusCode::NOT_FOUND.into_response() };
    let etag = format!("\"{}\"", asset_version());
    let is_versioned = versioned(&uri);
    let cache = if is_versioned { "public, max-age=31536000, immutable" } else { "no-cache" };
    let fresh = headers.get(header::IF_NONE_MATCH).and_then(|v| v.to_str().ok()).is_some_and(|v| v.split(',').any(|t| t.trim() == etag || t.trim() == "*"));
    let mut r = if fresh {
        StatusCode::NOT_MODIFIED.into_response()
    } else if is_versioned && path.ends_with(".js") {
        version_imports(&String::from_utf8_lossy(bytes), asset_version()).into_response()
    } else {
        bytes.into_response()
    };
    let h = r.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type(&path)));
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static(cache));
    if let Ok(v) = HeaderValue::from_str(&etag) {
        h.insert(header::ETAG, v);
    }
    r
}

/// `from "./x.js"` and `import "./x.js"` with `?v=` appended.
fn version_imports(text: &str, v: &str) -> String {
    let mut out = String::with_capacity(text.len() + 64);
    let mut rest = text;
    while let Some(i) = rest.find("\"./") {
        let (head, tail) = rest.split_at(i);
        out.push_str(head);
        match tail[1..].find('"') {
            Some(j) if tail[1..1 + j].ends_with(".js") && !tail[1..1 + j].contains(char::is_whitespace) => {
                out.push('"');
                out.push_str(&tail[1..1 + j]);
                out.push_str("?v=");
                out.push_str(v);
                out.push('"');
                rest = &tail[2 + j..];
            }
            _ => {
                out.push('"');
                rest = &tail[1..];
            }
        }
    }
    out.push_str(rest);
    out
}

/// The figures' `<symbol>`s, inlined once in every participant page: `<use href="#duck">`
/// then needs no request, so nothing is fetched while a step is animated.
pub fn sprite() -> &'static str {
    static S: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    S.get_or_init(|| {
        let text = String::from_utf8_lossy(file("img/figures.svg").unwrap_or_default());
        let body = text.split_once('>').map(|(_, b)| b).unwrap_or("");
        let body = body.rsplit_once("</svg>").map(|(b, _)| b).unwrap_or(body);
        format!("<svg class=\"sprite\" width=\"0\" height=\"0\" aria-hidden=\"true\" focusable=\"false\" id=\"figures\">{body}</svg>")
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_file_under_static_is_embedded_in_order() {
        fn walk(root: &std::path::Path, dir: &std::path::Path, out: &mut Vec<String>) {
            for e in std::fs::read_dir(dir).unwrap().flatten() {
                let p = e.path();
                if p.is_dir() {
                    walk(root, &p, out)
                } else {
                    out.push(p.strip_prefix(root).unwrap().to_string_lossy().replace('\\', "/"));
                }
            }
        }
        let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("static");
        let mut on_disk = Vec::new();
        walk(&root, &root, &mut on_disk);
        on_disk.sort();
        let embedded: Vec<String> = FILES.iter().map(|(p, _)| p.to_string()).collect();
        assert_eq!(embedded, on_disk, "add a new static file to FILES in src/web/assets.rs");
        for (p, bytes) in FILES {
            assert_eq!(*bytes, std::fs::read(root.join(p)).unwrap().as_slice(), "{p}");
        }
    }

    #[test]
    fn relative_imports_get_the_version() {
        assert_eq!(version_imports("import { a } from \"./table.js\";\nimport \"./words.js\";", "v-1"), "import { a } from \"./table.js?v=v-1\";\nimport \"./words.js?v=v-1\";");
        assert_eq!(version_imports("const s = \"./not a module\";", "v-1"), "const s = \"./not a module\";");
    }
}
