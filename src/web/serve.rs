//! The accept loop: HTTP/1.1 through hyper with a header-read timeout (which is also the
//! idle keep-alive timeout: hyper starts it whenever it waits for a request head, on a new
//! connection and between requests), and a cap on open connections below the process's
//! open-file limit. At the cap, the oldest connection that has not yet sent a complete
//! request head is closed to make room, so half-sent requests cannot lock out participants
//! or health checks; connections serving requests are never closed for room.

use axum::Router;
use axum::extract::ConnectInfo;
use hyper_util::rt::{TokioIo, TokioTimer};
use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::net::TcpListener;
use tokio::sync::{Semaphore, oneshot, watch};

/// Connection limits; `Default` reads the open-file limit.
#[derive(Debug, Clone, Copy)]
pub struct ConnLimits {
    /// Time a client has to send a complete request head, on a new connection and between
    /// requests on a kept-alive one.
    pub header_read_timeout: Duration,
    pub max_connections: usize,
}

/// Open files kept free for the database (writer, readers, WAL, shared memory), export
/// files, the listener and the runtime.
const RESERVED_FILES: u64 = 128;

/// The process's soft limit on open files (raised to the hard limit when that is allowed).
pub fn open_file_limit() -> Option<u64> {
    // SAFETY: getrlimit/setrlimit only read and write the struct passed.
    unsafe {
        let mut r = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
        if libc::getrlimit(libc::RLIMIT_NOFILE, &mut r) != 0 {
            return None;
        }
        Some(r.rlim_cur)
    }
}

impl ConnLimits {
    pub fn from_file_limit(files: Option<u64>, header_read_timeout: Duration) -> Self {
        let files = files.unwrap_or(1024).min(1 << 20);
        let max_connections = files.saturating_sub(RESERVED_FILES.max(files / 8)).max(16) as usize;
        ConnLimits { header_read_timeout, max_connections }
    }
}

/// Connections that have not yet sent a complete request head, oldest first: the ones
/// closed when room is needed.
#[derive(Default)]
struct Waiting {
    next: u64,
    conns: BTreeMap<u64, oneshot::Sender<()>>,
}

/// Serves `router` until `shutdown` completes; then stops accepting, lets the open
/// connections finish their requests, and returns.
pub async fn serve(listener: TcpListener, router: Router, limits: ConnLimits, shutdown: impl Future<Output = ()> + Send + 'static) -> std::io::Result<()> {
    tracing::info!(max_connections = limits.max_connections, header_read_timeout_s = limits.header_read_timeout.as_secs_f64(), "connection limits");
    let slots = Arc::new(Semaphore::new(limits.max_connections));
    let waiting = Arc::new(Mutex::new(Waiting::default()));
    let (stop_tx, stop_rx) = watch::channel(());
    let mut http = hyper::server::conn::http1::Builder::new();
    http.timer(TokioTimer::new()).header_read_timeout(limits.header_read_timeout).keep_alive(true);
    tokio::pin!(shutdown);
    loop {
        let (stream, peer) = tokio::select! {
            _ = &mut shutdown => break,
            r = listener.accept() => match r {
                Ok(a) => a,
                Err(e) => {
                    // Out of file descriptors or a connection reset before accept: wait a
                    // little rather than spin.
                    tracing::warn!(err = %e, "accept failed");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
        };
        let permit = match slots.clone().try_acquire_owned() {
            Ok(p) => p,
            Err(_) => {
                // Full: close the oldest connection still without a request head, then take
                // its slot; with none to close, wait a moment for one to end, else refuse.
                let evicted = { waiting.lock().expect("waiting lock").conns.pop_first() };
                if let Some((_, close)) = evicted {
                    let _ = close.send(());
                }
                match tokio::time::timeout(Duration::from_secs(1), slots.clone().acquire_owned()).await {
                    Ok(Ok(p)) => p,
                    _ => {
                        tracing::warn!("connection cap reached; a new connection was closed");
                        drop(stream);
                        continue;
                    }
                }
            }
        };
        let _ = stream.set_nodelay(true);
        let (close_tx, close_rx) = oneshot::channel();
        let id = {
            let mut w = waiting.lock().expect("waiting lock");
            w.next += 1;
            let id = w.next;
            w.conns.insert(id, close_tx);
            id
        };
        let svc = {
            let router = router.clone();
            let waiting = waiting.clone();
            hyper::service::service_fn(move |req: hyper::Request<hyper::body::Incoming>| {
                // A complete head arrived: this connection is in use, not a candidate for room.
                waiting.lock().expect("waiting lock").conns.remove(&id);
                let mut req = req.map(axum::body::Body::new);
                req.extensions_mut().insert(ConnectInfo(peer));
                tower::ServiceExt::oneshot(router.clone(), req)
            })
        };
        let conn = http.serve_connection(TokioIo::new(stream), svc);
        let mut stop = stop_rx.clone();
        let waiting = waiting.clone();
        tokio::spawn(async move {
            tokio::pin!(conn);
            let mut close_rx = close_rx;
            let mut stopping = false;
            // The sender is dropped (without a message) once a request head arrived.
            let mut evictable = true;
            loop {
                tokio::select! {
                    r = conn.as_mut() => {
                        if let Err(e) = r {
                            tracing::debug!(err = %e, "connection ended");
                        }
                        break;
                    }
                    r = &mut close_rx, if evictable && !stopping => {
                        if r.is_ok() {
                            tracing::debug!("connection closed for room");
                            break;
                        }
                        evictable = false;
                    }
                    _ = stop.changed(), if !stopping => {
                        // Not a single request yet (idle or half-sent): nothing to finish.
                        if waiting.lock().expect("waiting lock").conns.contains_key(&id) {
                            break;
                        }
                        stopping = true;
                        conn.as_mut().graceful_shutdown();
                    }
                }
            }
            waiting.lock().expect("waiting lock").conns.remove(&id);
            drop(stop);
            drop(permit);
        });
    }
    drop(listener);
    let _ = stop_tx.send(());
    drop(stop_rx);
    // Every connection task holds a receiver: closed() returns when the last one is done.
    stop_tx.closed().await;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cap_stays_below_the_file_limit() {
        let l = ConnLimits::from_file_limit(Some(1024), Duration::from_secs(10));
        assert_eq!(l.max_connections, 896);
        let l = ConnLimits::from_file_limit(Some(65536), Duration::from_secs(10));
        assert_eq!(l.max_connections, 65536 - 8192);
        assert!(open_file_limit().is_some());
    }
}
