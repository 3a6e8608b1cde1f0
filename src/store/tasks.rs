//! Work the store runs off the request's own task: on a task of its own (so that a request
//! dropped half-way leaves nothing half-done) or on a blocking thread (so that a wait for
//! the disk or a lock holds up no runtime thread).

/// Runs `work` on a task of its own and waits for it: a request dropped half-way (its
/// client went away) while it waits must neither leave a batch open that nobody commits nor
/// leave queued turns unstored.
pub(super) async fn detached<T: Send + 'static>(work: impl Future<Output = T> + Send + 'static) -> T {
    joined(tokio::spawn(work)).await
}

/// Runs `work` on a blocking thread and waits for it.
pub(super) async fn blocking<T: Send + 'static>(work: impl FnOnce() -> T + Send + 'static) -> T {
    joined(tokio::task::spawn_blocking(work)).await
}

/// What a task or blocking work returns; its panic goes on here. Cancelled or never started:
/// the runtime is shutting down and drops this request too.
async fn joined<T>(task: tokio::task::JoinHandle<T>) -> T {
    match task.await {
        Ok(v) => v,
        Err(e) if e.is_panic() => std::panic::resume_unwind(e.into_panic()),
        Err(_) => std::future::pending().await,
    }
}
