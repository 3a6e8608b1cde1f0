//! The accept loop: HTTP/1.1 through hyper with a header-read timeout (which is also the
//! idle keep-alive timeout: hyper starts it whenever it waits for a request head, on a new
//! connection and between requests), and a cap on open connections below the process's
//! open-file limit (raised to its hard limit at start). At the cap, the connection idle the
//! longest (one waiting for a request head: new, half-sent, or kept alive between requests)
//! is closed to make room, so neither half-sent requests nor connections that send a request
//! now and then can lock out participants or health checks; a connection is never closed
//! while one of its requests is being answered. The loop itself never waits: a connection
//! accepted at the cap waits for its room on a task of its own.

use axum::Router;
use axum::extract::ConnectInfo;
use hyper_util::rt::{TokioIo, TokioTimer};
use std::collections::BTreeMap;
use std::pin::Pin;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::time::Duration;
use tokio::net::TcpListener;
use tokio::sync::{Notify, Semaphore, watch};

/// Connection limits; `Default` reads the open-file limit.
#[derive(Debug, Clone, Copy)]
pub struct ConnLimits {
    /// Time a client has to send a complete request head, on a new connection and between
    /// requests on a kept-alive one.
    pub header_read_timeout: Duration,
    pub max_connections: usize,
}

/// Open files kept free for the database (writer, readers, WAL, shared memory), export
/// files, the listener, the connections waiting for room and the runtime.
const RESERVED_FILES: u64 = 128;

/// Connections accepted at the cap that wait for room at once; beyond, a new connection is
/// closed at once. Within `RESERVED_FILES`.
const WAITING_FOR_ROOM: usize = 64;

/// How long a connection accepted at the cap waits for room before it is closed.
const ROOM_WAIT: Duration = Duration::from_secs(1);

/// The process's soft limit on open files.
pub fn open_file_limit() -> Option<u64> {
    limits().map(|(soft, _)| soft)
}

fn limits() -> Option<(u64, u64)> {
    // SAFETY: getrlimit only writes the struct passed.
    unsafe {
        let mut r = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
        (libc::getrlimit(libc::RLIMIT_NOFILE, &mut r) == 0).then_some((r.rlim_cur, r.rlim_max))
    }
}

/// Raises the soft open-file limit to the hard one (systemd's default soft limit is 1,024,
/// its hard limit 524,288) and returns the limit in force; logs both.
pub fn raise_open_file_limit() -> Option<u64> {
    let (soft, hard) = limits()?;
    if soft < hard {
        let r = libc::rlimit { rlim_cur: hard, rlim_max: hard };
        // SAFETY: setrlimit only reads the struct passed.
        if unsafe { libc::setrlimit(libc::RLIMIT_NOFILE, &r) } != 0 {
            tracing::warn!(soft, hard, err = %std::io::Error::last_os_error(), "the open-file limit could not be raised to its hard limit");
        }
    }
    let now = open_file_limit();
    tracing::info!(soft_at_start = soft, hard, soft = ?now, "open-file limit");
    now
}

impl ConnLimits {
    pub fn from_file_limit(files: Option<u64>, header_read_timeout: Duration) -> Self {
        let files = files.unwrap_or(1024).min(1 << 20);
        let max_connections = files.saturating_sub(RESERVED_FILES.max(files / 8)).max(16) as usize;
        ConnLimits { header_read_timeout, max_connections }
    }
}

/// What a connection's task and its requests share.
#[derive(Default)]
struct Conn {
    /// Its key among the idle ones; 0 while it is not there.
    idle_key: AtomicU64,
    /// Requests being answered (their answer's body not yet sent).
    serving: AtomicUsize,
    /// Told when the connection is closed for room.
    close: Notify,
}

/// The connections waiting for a request head, idlest first: the ones closed for room.
#[derive(Default)]
struct Idle {
    next: u64,
    conns: BTreeMap<u64, Arc<Conn>>,
}

#[derive(Default)]
struct IdleConns(Mutex<Idle>);

impl IdleConns {
    /// The connection waits for a request head from now on.
    fn park(&self, c: &Arc<Conn>) {
        let mut idle = self.0.lock().expect("idle lock");
        idle.next += 1;
        let key = idle.next;
        c.idle_key.store(key, Ordering::Relaxed);
        idle.conns.insert(key, c.clone());
    }

    /// A request arrived, or the connection ended.
    fn unpark(&self, c: &Conn) {
        let mut idle = self.0.lock().expect("idle lock");
        let key = c.idle_key.swap(0, Ordering::Relaxed);
        if key != 0 {
            idle.conns.remove(&key);
        }
    }

    /// Tells the idlest connection to close; `false` when every connection is answering.
    fn close_idlest(&self) -> bool {
        let mut idle = self.0.lock().expect("idle lock");
        let Some((_, c)) = idle.conns.pop_first() else { return false };
        c.idle_key.store(0, Ordering::Relaxed);
        c.close.notify_one();
        true
    }
}

/// An answer's body that, once sent (or dropped), puts its connection back among the idle
/// ones when no other request of it is being answered.
struct Answered {
    body: axum::body::Body,
    conn: Arc<Conn>,
    idle: Arc<IdleConns>,
}

impl hyper::body::Body for Answered {
    type Data = axum::body::Bytes;
    type Error = axum::Error;

    fn poll_frame(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Result<hyper::body::Frame<Self::Data>, Self::Error>>> {
        Pin::new(&mut self.body).poll_frame(cx)
    }
    fn is_end_stream(&self) -> bool {
        self.body.is_end_stream()
    }
    fn size_hint(&self) -> hyper::body::SizeHint {
        self.body.size_hint()
    }
}

impl Drop for Answered {
    fn drop(&mut self) {
        if self.conn.serving.fetch_sub(1, Ordering::AcqRel) == 1 {
            self.idle.park(&self.conn);
        }
    }
}

/// Serves `router` until `shutdown` completes; then stops accepting, lets the open
/// connections finish their requests, and returns.
pub async fn serve(listener: TcpListener, router: Router, limits: ConnLimits, shutdown: impl Future<Output = ()> + Send + 'static) -> std::io::Result<()> {
    tracing::info!(max_connections = limits.max_connections, header_read_timeout_s = limits.header_read_timeout.as_secs_f64(), "connection limits");
    let slots = Arc::new(Semaphore::new(limits.max_connections));
    let waiting_for_room = Arc::new(Semaphore::new(WAITING_FOR_ROOM));
    let idle = Arc::new(IdleConns::default());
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
        // At the cap: the idlest connection is told to close, and this one waits for the
        // room on its own task (at most `WAITING_FOR_ROOM` of them at once).
        let room = match slots.clone().try_acquire_owned() {
            Ok(p) => Ok(p),
            Err(_) => {
                idle.close_idlest();
                match waiting_for_room.clone().try_acquire_owned() {
                    Ok(w) => Err(w),
                    Err(_) => {
                        tracing::warn!("connection cap reached and connections already wait for room; a new connection was closed");
                        drop(stream);
                        continue;
                    }
                }
            }
        };
        let _ = stream.set_nodelay(true);
        let conn_state = Arc::new(Conn::default());
        let svc = {
            let (router, conn_state, idle) = (router.clone(), conn_state.clone(), idle.clone());
            hyper::service::service_fn(move |req: hyper::Request<hyper::body::Incoming>| {
                // A complete head arrived: this connection is in use, not a candidate for room.
                conn_state.serving.fetch_add(1, Ordering::AcqRel);
                idle.unpark(&conn_state);
                let mut req = req.map(axum::body::Body::new);
                req.extensions_mut().insert(ConnectInfo(peer));
                let (router, conn, idle) = (router.clone(), conn_state.clone(), idle.clone());
                async move {
                    let r = tower::ServiceExt::oneshot(router, req).await;
                    r.map(|r| r.map(|body| Answered { body, conn, idle }))
                }
            })
        };
        let mut stop = stop_rx.clone();
        let (slots, idle, http) = (slots.clone(), idle.clone(), http.clone());
        tokio::spawn(async move {
            let _permit = match room {
                Ok(p) => p,
                Err(waiting) => match tokio::time::timeout(ROOM_WAIT, slots.acquire_owned()).await {
                    Ok(Ok(p)) => {
                        drop(waiting);
                        p
                    }
                    _ => {
                        tracing::warn!("connection cap reached and no connection idle; a new connection was closed");
                        return;
                    }
                },
            };
            // Among the idle only with its room: one still waiting for room frees none when
            // closed, and being told to close then would end it as soon as it got in, before
            // its request was read (a fresh health check reset during a flood).
            idle.park(&conn_state);
            let conn = http.serve_connection(TokioIo::new(stream), svc);
            tokio::pin!(conn);
            let mut stopping = false;
            loop {
                tokio::select! {
                    r = conn.as_mut() => {
                        if let Err(e) = r {
                            tracing::debug!(err = %e, "connection ended");
                        }
                        break;
                    }
                    _ = conn_state.close.notified(), if !stopping => {
                        // Told while idle; a request that arrived since is answered first,
                        // and the connection goes back among the idle ones after it.
                        if conn_state.serving.load(Ordering::Acquire) == 0 {
                            tracing::debug!("connection closed for room");
                            break;
                        }
                    }
                    _ = stop.changed(), if !stopping => {
                        // Waiting for a request head (new, idle or half-sent): nothing to finish.
                        if conn_state.serving.load(Ordering::Acquire) == 0 {
                            break;
                        }
                        stopping = true;
                        conn.as_mut().graceful_shutdown();
                    }
                }
            }
            idle.unpark(&conn_state);
            drop(stop);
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

    /// At the cap, a new connection that sends its request while later connections keep
    /// arriving is answered: the connections closed for room are ones holding room.
    #[tokio::test]
    async fn a_request_waiting_for_room_is_answered_while_a_flood_goes_on() {
        use tokio::io::{AsyncReadExt, AsyncWriteExt};
        use tokio::net::TcpStream;
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let router = Router::new().route("/healthz", axum::routing::get(|| async { "ok" }));
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let limits = ConnLimits { header_read_timeout: Duration::from_secs(30), max_connections: 4 };
        let server = tokio::spawn(serve(listener, router, limits, async move {
            let _ = stopped.await;
        }));
        let half_sent = || async {
            let mut c = TcpStream::connect(addr).await.unwrap();
            c.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\n").await.unwrap();
            c
        };
        let mut flood = Vec::new();
        for _ in 0..4 {
            flood.push(half_sent().await);
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
        for _ in 0..20 {
            let mut check = TcpStream::connect(addr).await.unwrap();
            check.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n").await.unwrap();
            for _ in 0..6 {
                flood.push(half_sent().await);
            }
            let mut answer = Vec::new();
            let read = tokio::time::timeout(Duration::from_secs(5), check.read_to_end(&mut answer)).await;
            let answer = String::from_utf8_lossy(&answer);
            assert!(matches!(read, Ok(Ok(_))) && answer.starts_with("HTTP/1.1 200"), "{read:?}: {answer:?}");
        }
        drop(flood);
        stop.send(()).unwrap();
        server.await.unwrap().unwrap();
    }
}
