//! The checkpoint's writer thread ([`CheckpointWriter`]): the estimator's loop hands it a
//! filled buffer and goes on; the thread writes it (a temporary file renamed over the old one,
//! [`checkpoint::store`]) and gives the buffer back. A write that blocks on a busy disk (218 ms
//! was seen in the loop) never delays a pose. Two buffers go back and forth between the loop
//! and the writer, nothing is allocated per checkpoint; while the writer is busy no
//! checkpoint is made.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::time::Instant;

use tracing::warn;

use crate::checkpoint;
use crate::{LoopCounters, Node};

/// The checkpoint's writer thread and the buffers it shares with the loop.
pub struct CheckpointWriter {
    path: PathBuf,
    /// To the writer: a filled buffer.
    to: Option<SyncSender<Vec<u8>>>,
    /// Back: the buffer, the write's error, its duration in µs.
    back: Receiver<(Vec<u8>, Option<std::io::Error>, u64)>,
    /// A buffer the loop may fill (`None` while both are with the writer).
    spare: Option<Vec<u8>>,
    /// The other buffer, before its first trip.
    second: Option<Vec<u8>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl CheckpointWriter {
    /// Starts the writer thread for checkpoints at `path` (if the thread cannot be started,
    /// no checkpoint is written and the loop goes on).
    pub fn start(path: &Path) -> CheckpointWriter {
        let (to, rx) = sync_channel::<Vec<u8>>(1);
        let (tx, back) = sync_channel(2);
        let (p, tmp) = (path.to_path_buf(), checkpoint::temporary_path(path));
        let thread = std::thread::Builder::new()
            .name("checkpoint".into())
            .spawn(move || {
                for buf in rx {
                    let began = Instant::now();
                    let err = checkpoint::store(&p, &tmp, &buf).err();
                    let us = began.elapsed().as_micros().min(u128::from(u64::MAX)) as u64;
                    if tx.send((buf, err, us)).is_err() {
                        return;
                    }
                }
            })
            .ok();
        CheckpointWriter {
            path: path.to_path_buf(),
            to: thread.is_some().then_some(to),
            back,
            spare: Some(Vec::new()),
            second: Some(Vec::new()),
            thread,
        }
    }

    /// Takes back the buffers of finished writes, counting their time and failures.
    pub fn collect(&mut self, node: &mut Node, io: &mut LoopCounters) {
        while let Ok((buf, err, us)) = self.back.try_recv() {
            io.max_checkpoint_write_us = io.max_checkpoint_write_us.max(us);
            if let Some(e) = err
                && node.checkpoint_failed()
            {
                warn!(path = %self.path.display(), %e, "checkpoint not written");
            }
            if self.spare.is_none() {
                self.spare = Some(buf);
            } else {
                self.second = Some(buf);
            }
        }
    }

    /// Hands the node's checkpoint at `now_ns` to the writer, when one is due and a buffer is
    /// free.
    pub fn offer(&mut self, node: &mut Node, now_ns: u64) {
        let (Some(to), Some(buf)) = (&self.to, &mut self.spare) else {
            return;
        };
        if !node.checkpoint(now_ns, buf) {
            return;
        }
        let Some(full) = self.spare.take() else {
            return;
        };
        if let Err(e) = to.try_send(full) {
            // The writer still has one: keep this buffer for the next time.
            let (TrySendError::Full(b) | TrySendError::Disconnected(b)) = e;
            self.spare = Some(b);
        } else {
            self.spare = self.second.take();
        }
    }

    /// The last write finished (the thread joined), its figures counted.
    pub fn finish(&mut self, node: &mut Node, io: &mut LoopCounters) {
        self.to = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        self.collect(node, io);
    }
}
