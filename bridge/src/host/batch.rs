//! `catchds/gym/batch/step`: many envs in one query, checked first, run on the worker
//! threads, recorded while their locks are held.

use super::*;

impl EnvHost {
    /// Answers a [`BatchStep`] (encoded in `bytes`): the encoded [`BatchReply`], or why
    /// the whole batch was refused (then no item ran).
    pub fn batch(&self, bytes: &[u8], started: Instant) -> Result<Vec<u8>, ServiceError> {
        let req = codec::decode::<BatchStep>(bytes).map_err(|e| self.refused(bad_request(e)))?;
        let (out, threads) = self.batch_transitions_of(&req, started)?;
        let server_us = started.elapsed().as_secs_f64() * 1e6;
        Ok(codec::encode(&BatchReply::from_transitions(
            out,
            crate::spec::OBS_DIM,
            server_us,
            threads as u32,
        )))
    }

    /// Runs a decoded [`BatchStep`]: its transitions in item order and the worker threads
    /// it was spread over, or why the whole batch was refused (then no item ran). What
    /// [`EnvHost::batch`] encodes; the in-process vector env writes them into its arrays.
    pub fn batch_transitions_of(
        &self,
        req: &BatchStep,
        started: Instant,
    ) -> Result<(Vec<Transition>, usize), ServiceError> {
        let order = self.batch_order(&req.items)?;
        let mut guards: Vec<(usize, MutexGuard<'_, SlotState>)> =
            order.iter().map(|&(i, k)| (k, self.slots[i].lock())).collect();
        let now = Instant::now();
        self.admit_batch(req, &order, &mut guards, now)?;
        // A helper thread pays for itself only with a few envs each: on a loaded machine a
        // new thread can wait milliseconds for a core, which a 2-env batch would feel.
        let threads = self
            .cfg
            .threads
            .clamp(1, (guards.len() / MIN_ENVS_PER_THREAD).max(1));
        let mut by_item = run_batch(&req.items, req.client, now, threads, &mut guards);
        self.settle_batch(&req.items, &mut guards, &mut by_item, started);
        drop(guards);
        let out = self.batch_transitions(&req.items, by_item)?;
        self.counters.batches.fetch_add(1, Ordering::Relaxed);
        Ok((out, threads))
    }

    /// `(slot, item)` per item, in slot order (the order the locks are taken in).
    pub(super) fn batch_order(&self, items: &[BatchItem]) -> Result<Vec<(usize, usize)>, ServiceError> {
        let mut order = Vec::with_capacity(items.len());
        for (k, item) in items.iter().enumerate() {
            match self.index.get(&item.env) {
                Some(&i) => order.push((i, k)),
                None => {
                    return Err(self.refused(bad_request(format!(
                        "batch item {k}: no env {:?} on this server (it has envs {}..{})",
                        item.env,
                        0,
                        self.slots.len().saturating_sub(1)
                    ))));
                }
            }
        }
        order.sort_unstable();
        Ok(order)
    }

    /// Checks every item without changing anything, so that a refused batch leaves every
    /// env as it was; then reclaims the envs of idle clients that the batch resets.
    pub(super) fn admit_batch(
        &self,
        req: &BatchStep,
        order: &[(usize, usize)],
        guards: &mut [(usize, MutexGuard<'_, SlotState>)],
        now: Instant,
    ) -> Result<(), ServiceError> {
        let mut reclaims = Vec::new();
        for (&(i, k), (_, st)) in order.iter().zip(guards.iter_mut()) {
            let slot = &self.slots[i];
            let item = &req.items[k];
            let checked = self.admissible(slot, st, req.client, now).and_then(|reclaim| {
                match (&item.action, &item.reset) {
                    (Some(a), _) => {
                        // An idle client's env is not this client's episode either.
                        self.own(slot, st, req.client)?;
                        st.env.check_step(a).map_err(env_error).map(|()| false)
                    }
                    (None, Some(p)) => st.env.check_reset(p).map_err(env_error).map(|()| reclaim),
                    (None, None) => Err(bad_request("a batch item without action or reset")),
                }
            });
            match checked {
                Ok(true) => reclaims.push(i),
                Ok(false) => {}
                Err(e) => {
                    let e =
                        ServiceError::new(e.kind, format!("batch item {k} (env {}): {}", slot.id, e.message));
                    return Err(self.refuse(st, e));
                }
            }
        }
        for (&(i, _), (_, st)) in order.iter().zip(guards.iter_mut()) {
            if reclaims.contains(&i) {
                self.reclaim(&self.slots[i], st, "its client was idle past the timeout");
            }
        }
        Ok(())
    }

    /// Ends the episode of an env whose step the physics faulted on (its item comes back
    /// truncated, so that the other items' transitions, whose envs moved on, are not lost
    /// with a refused batch), and records every env's transition while the locks are held.
    pub(super) fn settle_batch(
        &self,
        items: &[BatchItem],
        guards: &mut [(usize, MutexGuard<'_, SlotState>)],
        by_item: &mut [Option<Result<Transition, EnvError>>],
        started: Instant,
    ) {
        for (k, st) in guards.iter_mut() {
            if items[*k].action.is_some()
                && let Some(Err(e @ (EnvError::Physics(_) | EnvError::Internal { .. }))) = &by_item[*k]
                && let Some(t) = st.env.fault_transition(started)
            {
                tracing::warn!(
                    env = items[*k].env.as_str(),
                    "batch item {k}: {e}; its episode ends truncated"
                );
                self.counters.faults.fetch_add(1, Ordering::Relaxed);
                by_item[*k] = Some(Ok(t));
            }
            if let Some(Ok(t)) = &by_item[*k] {
                let step = items[*k].action.is_some();
                self.record(st, t, step);
            }
        }
    }

    /// The transitions in item order, or the first item's error.
    pub(super) fn batch_transitions(
        &self,
        items: &[BatchItem],
        by_item: Vec<Option<Result<Transition, EnvError>>>,
    ) -> Result<Vec<Transition>, ServiceError> {
        let mut out = Vec::with_capacity(items.len());
        for (k, r) in by_item.into_iter().enumerate() {
            match r {
                Some(Ok(t)) => out.push(t),
                Some(Err(e)) => {
                    return Err(self.refused(ServiceError::new(
                        e.kind(),
                        format!(
                            "batch item {k} (env {}): {e}; the other items of the batch were run",
                            items[k].env
                        ),
                    )));
                }
                None => {
                    return Err(self.refused(ServiceError::new(
                        ErrorKind::Fault,
                        format!(
                            "batch item {k} (env {}) was not run (worker failed)",
                            items[k].env
                        ),
                    )));
                }
            }
        }
        Ok(out)
    }
}

/// Runs the admitted items on `threads` threads; each env's result at its item's index.
///
/// A work queue: resets (a settled world copied and a scene set up, the longest items) first, then steps; each worker takes the
/// next item, so one long reset does not leave the other core idle.
fn run_batch(
    items: &[BatchItem],
    client: u64,
    now: Instant,
    threads: usize,
    guards: &mut [(usize, MutexGuard<'_, SlotState>)],
) -> Vec<Option<Result<Transition, EnvError>>> {
    let mut work: Vec<(usize, &mut SlotState)> = guards.iter_mut().map(|(k, g)| (*k, &mut **g)).collect();
    work.sort_by_key(|(k, _)| items[*k].reset.is_none());
    let work: Vec<Mutex<(usize, &mut SlotState)>> = work.into_iter().map(Mutex::new).collect();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let run = || -> Vec<(usize, Result<Transition, EnvError>)> {
        let mut out = Vec::new();
        loop {
            let i = next.fetch_add(1, Ordering::Relaxed);
            let Some(cell) = work.get(i) else { break };
            let mut guard = cell.lock().unwrap_or_else(|p| p.into_inner());
            let (k, st) = &mut *guard;
            let item = &items[*k];
            let result = match (&item.action, &item.reset) {
                (Some(a), _) => st.env.step(a),
                (None, Some(p)) => st.env.reset(p),
                (None, None) => unreachable!("checked by admit_batch"),
            };
            if result.is_ok() {
                st.last_used = now;
                if item.reset.is_some() {
                    st.claim = Some(client);
                }
            }
            out.push((*k, result));
        }
        out
    };
    let mut results: Vec<(usize, Result<Transition, EnvError>)> = Vec::with_capacity(work.len());
    if threads <= 1 {
        results = run();
    } else {
        std::thread::scope(|s| {
            let run = &run;
            let handles: Vec<_> = (1..threads).map(|_| s.spawn(run)).collect();
            results.extend(run());
            for h in handles {
                match h.join() {
                    Ok(r) => results.extend(r),
                    Err(_) => tracing::error!("a batch worker panicked"),
                }
            }
        });
    }
    drop(work);
    let mut by_item: Vec<Option<Result<Transition, EnvError>>> = (0..items.len()).map(|_| None).collect();
    for (k, r) in results {
        by_item[k] = Some(r);
    }
    by_item
}
