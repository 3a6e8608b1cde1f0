//! A request's body as it arrived: read and bounded by the web layer before the request took
//! a place, interpreted by the use case only after its stage check, so that a request for
//! another step is refused as such whatever it carries (SPEC section 4).

use super::{AppError, AppResult};
use bytes::Bytes;

pub struct RequestBody {
    /// Sent as `Content-Type: application/json`.
    json: bool,
    bytes: Bytes,
}

impl RequestBody {
    pub fn new(content_type: Option<&str>, bytes: Bytes) -> Self {
        let json = content_type.and_then(|ct| ct.split(';').next()).is_some_and(|m| m.trim().eq_ignore_ascii_case("application/json"));
        RequestBody { json, bytes }
    }

    /// The body as `T`: other content types are refused (415), malformed or ill-typed JSON
    /// too (422), each with a sentence that says what was wrong.
    pub fn json<T: serde::de::DeserializeOwned>(&self) -> AppResult<T> {
        if !self.json {
            return Err(AppError::NotJson("send the body as Content-Type: application/json".into()));
        }
        serde_json::from_slice(&self.bytes).map_err(|e| AppError::invalid("invalid_body", format!("the request body is not valid: {e}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_json_is_read_and_a_bad_body_says_why() {
        let b = RequestBody::new(Some("application/json; charset=utf-8"), Bytes::from_static(b"{\"turn\": 1}"));
        assert_eq!(b.json::<serde_json::Value>().unwrap()["turn"], 1);
        let b = RequestBody::new(Some("text/plain"), Bytes::from_static(b"{}"));
        assert!(matches!(b.json::<serde_json::Value>(), Err(AppError::NotJson(_))));
        let b = RequestBody::new(None, Bytes::from_static(b"{}"));
        assert!(matches!(b.json::<serde_json::Value>(), Err(AppError::NotJson(_))));
        let b = RequestBody::new(Some("APPLICATION/JSON"), Bytes::from_static(b"{"));
        assert!(matches!(b.json::<serde_json::Value>(), Err(AppError::Invalid { code: "invalid_body", .. })));
    }
}
