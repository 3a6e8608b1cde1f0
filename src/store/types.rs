//! Typed columns: the study's own types stored as TEXT (the pure layer knows no driver; the
//! impls live here), for rusqlite's rows and for the exports' sqlx rows alike. Migrations
//! 0002 and 0003 CHECK the same values. JSON columns (a round order, counts) are read here too.

use crate::study::{Phase, Stage};
use rusqlite::types::{FromSql, FromSqlError, FromSqlResult, ToSql, ToSqlOutput, ValueRef};
use sqlx::error::BoxDynError;
use sqlx::sqlite::{Sqlite, SqliteTypeInfo, SqliteValueRef};
use sqlx::{Decode, Type};

/// A study type stored as its name.
trait Named: Sized + Copy + 'static {
    const WHAT: &'static str;
    fn name(self) -> &'static str;
    fn of_name(s: &str) -> Option<Self>;
}

impl Named for Stage {
    const WHAT: &'static str = "stage";
    fn name(self) -> &'static str {
        self.as_str()
    }
    fn of_name(s: &str) -> Option<Self> {
        Stage::parse(s)
    }
}

impl Named for Phase {
    const WHAT: &'static str = "phase";
    fn name(self) -> &'static str {
        self.as_str()
    }
    fn of_name(s: &str) -> Option<Self> {
        Phase::parse(s)
    }
}

fn named<T: Named>(v: ValueRef<'_>) -> FromSqlResult<T> {
    let s = v.as_str()?;
    T::of_name(s).ok_or_else(|| FromSqlError::Other(format!("not a {}: {s:?}", T::WHAT).into()))
}

macro_rules! named_column {
    ($t:ty) => {
        impl FromSql for $t {
            fn column_result(v: ValueRef<'_>) -> FromSqlResult<Self> {
                named(v)
            }
        }

        impl ToSql for $t {
            fn to_sql(&self) -> rusqlite::Result<ToSqlOutput<'_>> {
                Ok(ToSqlOutput::from(self.name()))
            }
        }

        impl Type<Sqlite> for $t {
            fn type_info() -> SqliteTypeInfo {
                <str as Type<Sqlite>>::type_info()
            }
            fn compatible(ty: &SqliteTypeInfo) -> bool {
                <str as Type<Sqlite>>::compatible(ty)
            }
        }

        impl<'r> Decode<'r, Sqlite> for $t {
            fn decode(value: SqliteValueRef<'r>) -> Result<Self, BoxDynError> {
                let s = <&str as Decode<Sqlite>>::decode(value)?;
                <$t as Named>::of_name(s).ok_or_else(|| format!("not a {}: {s:?}", <$t as Named>::WHAT).into())
            }
        }
    };
}

named_column!(Stage);
named_column!(Phase);

/// A JSON column of a rusqlite row (a round order, counts).
pub(super) fn json<T: serde::de::DeserializeOwned>(row: &rusqlite::Row, i: usize) -> rusqlite::Result<T> {
    let text: String = row.get(i)?;
    serde_json::from_str(&text).map_err(|e| rusqlite::Error::FromSqlConversionFailure(i, rusqlite::types::Type::Text, Box::new(e)))
}

/// A value as its JSON column holds it.
pub(super) fn to_json<T: serde::Serialize + ?Sized>(v: &T) -> String {
    serde_json::to_string(v).expect("names and counts serialise")
}

#[cfg(test)]
mod tests {
    use crate::study::{Phase, Stage};

    #[test]
    fn stages_and_phases_go_in_and_come_out_by_name() {
        let db = rusqlite::Connection::open_in_memory().unwrap();
        for s in Stage::ALL {
            let (name, back): (String, Stage) = db.query_row("SELECT ?1, ?1", [s], |r| Ok((r.get(0)?, r.get(1)?))).unwrap();
            assert_eq!((name.as_str(), back), (s.as_str(), s));
        }
        for p in Phase::ALL {
            let back: Phase = db.query_row("SELECT ?", [p], |r| r.get(0)).unwrap();
            assert_eq!(back, p);
        }
        assert!(db.query_row("SELECT 'lunch'", [], |r| r.get::<_, Phase>(0)).is_err());
    }
}
