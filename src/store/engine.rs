//! Settings of the one SQLite linked in (rusqlite's and sqlx's): those of each connection
//! the store opens itself (`configure_connection`), and process-wide ones made before
//! anything opens a connection, since SQLite reads them when it initialises
//! (`configure_sqlite`):
//!
//! - No memory statistics: SQLite counts every allocation under a global mutex for
//!   `sqlite3_memory_used`, which nothing here reads.
//! - Its allocations from mimalloc, as Rust's: SQLite allocates and frees pages and
//!   statements at every request, and glibc's malloc takes a lock and walks its bins for
//!   each, where mimalloc serves the thread from its own free list.

use rusqlite::{Connection, ffi};
use std::ffi::{c_int, c_void};

/// Each rusqlite connection the store opens (the writer, the in-line readers):
/// - Plans fixed when a statement is prepared (SQLite's query planner stability guarantee).
///   Without it, a statement whose plan SQLite guessed from a bound value (an equality
///   beside an ORDER BY, say) is marked for re-preparing by `clear_bindings`, which
///   rusqlite's statement cache calls each time it hands a statement out: the turns of a
///   game, a demonstration's plays, the questionnaire's order and the balance count were
///   parsed and planned again at every use.
/// - Statement journals (a statement that may fail half-way inside a savepoint) in memory,
///   not in a file opened and deleted per statement.
pub(super) fn configure_connection(conn: &Connection) -> rusqlite::Result<()> {
    conn.set_db_config(rusqlite::config::DbConfig::SQLITE_DBCONFIG_ENABLE_QPSG, true)?;
    conn.pragma_update(None, "temp_store", "MEMORY")?;
    Ok(())
}

unsafe extern "C" fn x_malloc(n: c_int) -> *mut c_void {
    // SAFETY: any size; SQLite never asks for a negative one.
    unsafe { libmimalloc_sys::mi_malloc(n.max(0) as usize) }
}

unsafe extern "C" fn x_free(p: *mut c_void) {
    // SAFETY: `p` came from x_malloc or x_realloc (SQLite frees only what it allocated).
    unsafe { libmimalloc_sys::mi_free(p) }
}

unsafe extern "C" fn x_realloc(p: *mut c_void, n: c_int) -> *mut c_void {
    // SAFETY: as x_free.
    unsafe { libmimalloc_sys::mi_realloc(p, n.max(0) as usize) }
}

unsafe extern "C" fn x_size(p: *mut c_void) -> c_int {
    // SAFETY: as x_free; the size is at least what was asked for.
    unsafe { libmimalloc_sys::mi_usable_size(p).min(c_int::MAX as usize) as c_int }
}

unsafe extern "C" fn x_roundup(n: c_int) -> c_int {
    (n.max(0) + 7) & !7
}

unsafe extern "C" fn x_init(_: *mut c_void) -> c_int {
    ffi::SQLITE_OK
}

unsafe extern "C" fn x_shutdown(_: *mut c_void) {}

/// Applies the settings; an error code when SQLite was initialised already (the settings
/// then stay SQLite's defaults, which are correct, only slower).
pub fn configure_sqlite() -> Result<(), c_int> {
    let methods = ffi::sqlite3_mem_methods {
        xMalloc: Some(x_malloc),
        xFree: Some(x_free),
        xRealloc: Some(x_realloc),
        xSize: Some(x_size),
        xRoundup: Some(x_roundup),
        xInit: Some(x_init),
        xShutdown: Some(x_shutdown),
        pAppData: std::ptr::null_mut(),
    };
    // SAFETY: both are documented to be called before sqlite3_initialize (they fail with
    // SQLITE_MISUSE after it); SQLite copies the methods.
    unsafe {
        let rc = ffi::sqlite3_config(ffi::SQLITE_CONFIG_MEMSTATUS, 0 as c_int);
        if rc != ffi::SQLITE_OK {
            return Err(rc);
        }
        let rc = ffi::sqlite3_config(ffi::SQLITE_CONFIG_MALLOC, &methods as *const ffi::sqlite3_mem_methods);
        if rc != ffi::SQLITE_OK {
            return Err(rc);
        }
    }
    Ok(())
}
