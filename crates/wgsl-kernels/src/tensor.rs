//! `f32` tensors in pooled storage buffers.
//!
//! Buffers come from a pool in power-of-two size classes and go back to it when the
//! last handle to a tensor drops. A buffer released while commands that use it may not
//! have been submitted waits until the next submit before it is handed out again, so a
//! `queue.write_buffer` into a reused buffer can never overtake a dispatch that reads
//! its old contents. After a warm-up, a run of forwards of one shape allocates nothing.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard};

/// What a pooled buffer is for: its usage flags.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum Kind {
    Storage,
    Uniform,
    Staging,
}

impl Kind {
    fn usage(self) -> wgpu::BufferUsages {
        match self {
            Kind::Storage => wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            Kind::Uniform => wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            Kind::Staging => wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        }
    }
}

type Class = (u64, Kind);

/// The size class of `bytes`: a power of two, at least 256 bytes.
fn class_of(bytes: u64, kind: Kind) -> Class {
    (bytes.max(256).next_power_of_two(), kind)
}

/// How much the pool holds: every buffer it has created (free, pending or in use).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PoolStats {
    pub buffers: usize,
    pub bytes: u64,
}

#[derive(Default)]
pub(crate) struct Pool {
    free: HashMap<Class, Vec<wgpu::Buffer>>,
    pending: Vec<(Class, wgpu::Buffer)>,
    stats: PoolStats,
}

/// The pool shared by a backend and its tensors.
#[derive(Clone, Default)]
pub(crate) struct SharedPool(Arc<Mutex<Pool>>);

impl SharedPool {
    fn lock(&self) -> MutexGuard<'_, Pool> {
        // A panic while the pool was locked cannot leave it inconsistent (every change
        // is one push or pop), so a poisoned lock is still usable.
        self.0.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// A buffer of at least `bytes` for `kind`.
    pub(crate) fn take(&self, device: &wgpu::Device, bytes: u64, kind: Kind) -> PooledBuffer {
        let class = class_of(bytes, kind);
        let mut pool = self.lock();
        let buffer = match pool.free.get_mut(&class).and_then(Vec::pop) {
            Some(b) => b,
            None => {
                pool.stats.buffers += 1;
                pool.stats.bytes += class.0;
                device.create_buffer(&wgpu::BufferDescriptor {
                    label: None,
                    size: class.0,
                    usage: kind.usage(),
                    mapped_at_creation: false,
                })
            }
        };
        PooledBuffer {
            buffer: Some(buffer),
            class,
            pool: self.clone(),
        }
    }

    /// After a submit: what was released before it can be handed out again.
    pub(crate) fn submitted(&self) {
        let mut pool = self.lock();
        let pending = std::mem::take(&mut pool.pending);
        for (class, buffer) in pending {
            pool.free.entry(class).or_default().push(buffer);
        }
    }

    pub(crate) fn stats(&self) -> PoolStats {
        self.lock().stats
    }
}

/// A buffer on loan from the pool.
pub(crate) struct PooledBuffer {
    buffer: Option<wgpu::Buffer>,
    class: Class,
    pool: SharedPool,
}

impl PooledBuffer {
    pub(crate) fn buffer(&self) -> &wgpu::Buffer {
        // Present until drop.
        self.buffer.as_ref().expect("a pooled buffer is present until dropped")
    }
}

impl Drop for PooledBuffer {
    fn drop(&mut self) {
        if let Some(buffer) = self.buffer.take() {
            self.pool.lock().pending.push((self.class, buffer));
        }
    }
}

/// A flat `f32` tensor on the GPU. Cloning shares the buffer.
#[derive(Clone)]
pub struct GpuTensor {
    pub(crate) storage: Arc<PooledBuffer>,
    pub len: usize,
    pub shape: Vec<usize>,
}

impl std::fmt::Debug for GpuTensor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "GpuTensor{:?}", self.shape)
    }
}

impl GpuTensor {
    pub(crate) fn buffer(&self) -> &wgpu::Buffer {
        self.storage.buffer()
    }

    /// Batch rows (the first dimension).
    pub fn batch(&self) -> usize {
        self.shape.first().copied().unwrap_or(0)
    }
}
