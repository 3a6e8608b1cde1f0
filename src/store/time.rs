//! The one time format of the database: UTC, milliseconds, `Z`, always 24 characters, so
//! that text order is time order (`2026-12-15T04:20:00.123Z`; the CHECKs of migration 0002
//! refuse anything else). It is also valid RFC 3339.

const TIME_FORMAT: &[time::format_description::BorrowedFormatItem<'static>] =
    time::macros::format_description!("[year]-[month]-[day]T[hour]:[minute]:[second].[subsecond digits:3]Z");

fn format_time(t: time::OffsetDateTime) -> String {
    t.to_offset(time::UtcOffset::UTC).format(TIME_FORMAT).expect("formats")
}

pub fn now() -> String {
    format_time(time::OffsetDateTime::now_utc())
}

pub fn minutes_ago(m: u32) -> String {
    format_time(time::OffsetDateTime::now_utc() - time::Duration::minutes(m as i64))
}

/// Milliseconds from one stored time to another; `None` when either does not parse.
pub fn millis_between(a: &str, b: &str) -> Option<f64> {
    use time::format_description::well_known::Rfc3339;
    let a = time::OffsetDateTime::parse(a, &Rfc3339).ok()?;
    let b = time::OffsetDateTime::parse(b, &Rfc3339).ok()?;
    Some((b - a).as_seconds_f64() * 1000.0)
}
