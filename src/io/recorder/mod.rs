//! Session recorder: every frame sent and received, with its time, to rotating tlogs in a
//! directory — without ever blocking or stopping navigation.
//!
//! Callers hand frames to a [`RecorderHandle`], which only `try_send`s into a bounded channel:
//! when the queue is full the frame is dropped and counted. A blocking task
//! ([`spawn_recorder`]) owns the files: it writes `<dir>/quadposnet-NNNNNN-YYYYmmdd-HHMMSS.tlog`
//! (a sequence number one above the highest already in `dir`, then the UTC time of the first
//! record), starts a new file when the next record would pass `max_file_bytes`, and deletes the
//! oldest of its own files beyond `keep_files`. "Oldest" is by sequence number, never by the
//! time in the name: a Pi without a real-time clock can boot with a stale clock, and a
//! time-ordered prune then deleted the current session's files instead of the old ones. The
//! sequence only grows, the file being written is never deleted, and names of older versions
//! (`quadposnet-YYYYmmdd-HHMMSS[-n].tlog`, no sequence) count as older than any numbered one. A failing disk (full, read-only, unplugged) costs only the frames that
//! could not be written: errors are counted, logged once per failure spell, and the task
//! retries with a fresh file after [`RETRY_AFTER`]. Storage goes through the [`TlogStore`]
//! trait so tests can inject failures.
//!
//! What survives the process dying (the release build aborts on a panic; systemd's watchdog
//! kills with SIGABRT; an operator may SIGKILL). The writer is write-through with bounded
//! buffering: it hands what it holds to the kernel whenever the queue runs empty, at
//! [`WRITE_CHUNK`] bytes and at least every [`WRITE_EVERY`], so a frame sits in this process
//! for at most that long (plus the writer thread's scheduling) and the kernel's page cache
//! keeps it whatever kills the process afterwards. Durability against power loss: the file is
//! fsynced (`sync_data`) when it is rotated and at shutdown. On a panic, the hook of
//! [`install_panic_flush`] (the daemon installs it) queues a flush marker behind every frame
//! already queued and waits up to [`PANIC_FLUSH_WAIT`] until the writer has written and
//! fsynced them, before the process aborts.
//!
//! Here: the settings, the storage seam, the handle, the task and the panic flush;
//! `writer.rs` the file-owning writer (rotation, pruning, failure spells); `names.rs` the
//! session files' names and their order.

mod names;
mod writer;

pub use names::{is_session_file, session_file_name};

use crate::io::tlog::is_complete_frame;
use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::mpsc;
use writer::SessionWriter;

/// After a write or create error, frames are dropped (and counted) for this long before a new
/// file is tried.
pub const RETRY_AFTER: Duration = Duration::from_secs(5);
/// Buffered bytes that force a write even while frames keep coming.
pub const WRITE_CHUNK: usize = 64 * 1024;
/// Buffered records are written at least this often, even while frames keep coming.
pub const WRITE_EVERY: Duration = Duration::from_millis(20);
/// How long a panic waits for the recorders to write and fsync what was queued before it.
pub const PANIC_FLUSH_WAIT: Duration = Duration::from_secs(1);
/// File name prefix of our tlogs.
pub const FILE_PREFIX: &str = "quadposnet-";

/// Recorder settings (the `[record]` configuration, as plain values).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecorderSettings {
    /// Directory for the tlogs (created if missing).
    pub dir: PathBuf,
    /// Start a new file when the next record would make the current one larger than this.
    pub max_file_bytes: u64,
    /// Keep at most this many of our files in `dir` (oldest deleted first); 0 keeps all.
    pub keep_files: u32,
    /// Frames the channel holds before callers' frames are dropped.
    pub queue_len: usize,
}

impl Default for RecorderSettings {
    fn default() -> Self {
        Self {
            dir: PathBuf::from("tlogs"),
            max_file_bytes: 64 * 1024 * 1024,
            keep_files: 50,
            queue_len: 4096,
        }
    }
}

impl From<&crate::config::RecordConfig> for RecorderSettings {
    fn from(c: &crate::config::RecordConfig) -> Self {
        Self {
            dir: c.dir.clone(),
            max_file_bytes: c.max_file_bytes,
            keep_files: c.keep_files,
            ..Self::default()
        }
    }
}

/// Which way a frame went (tlogs do not store it; it is counted).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Received from the link.
    Rx,
    /// Sent by us.
    Tx,
}

/// A tlog file being written: bytes, and a way to make them durable.
pub trait TlogFile: Write + Send {
    /// Make everything written so far durable (fsync of the data).
    fn sync(&mut self) -> std::io::Result<()>;
}

impl TlogFile for std::fs::File {
    fn sync(&mut self) -> std::io::Result<()> {
        self.sync_data()
    }
}

/// Where tlog files live. [`DirStore`] is the real one; tests inject failing ones.
pub trait TlogStore: Send + 'static {
    /// Create a new, empty file called `name`; `AlreadyExists` if it is taken.
    fn create(&mut self, name: &str) -> std::io::Result<Box<dyn TlogFile>>;
    /// Names of the files in the store.
    fn list(&mut self) -> std::io::Result<Vec<String>>;
    /// Delete a file.
    fn remove(&mut self, name: &str) -> std::io::Result<()>;
    /// Where `name` is, for logs and stats.
    fn path_of(&self, name: &str) -> PathBuf;
}

/// Files in a directory on disk.
#[derive(Debug, Clone)]
pub struct DirStore {
    dir: PathBuf,
}

impl DirStore {
    /// A store in `dir` (created on first use).
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self { dir: dir.into() }
    }
}

impl TlogStore for DirStore {
    fn create(&mut self, name: &str) -> std::io::Result<Box<dyn TlogFile>> {
        std::fs::create_dir_all(&self.dir)?;
        let f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(self.dir.join(name))?;
        Ok(Box::new(f))
    }

    fn list(&mut self) -> std::io::Result<Vec<String>> {
        let mut names = Vec::new();
        for e in std::fs::read_dir(&self.dir)? {
            if let Some(n) = e?.file_name().to_str() {
                names.push(n.to_string());
            }
        }
        Ok(names)
    }

    fn remove(&mut self, name: &str) -> std::io::Result<()> {
        std::fs::remove_file(self.dir.join(name))
    }

    fn path_of(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }
}

/// A snapshot of the recorder's counters.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RecorderStats {
    /// Frames received from the link and handed to the recorder.
    pub rx_frames: u64,
    /// Frames we sent and handed to the recorder.
    pub tx_frames: u64,
    /// Frames written to a file.
    pub frames_written: u64,
    /// Bytes written (all files).
    pub bytes_written: u64,
    /// Frames dropped because the queue was full (the writer could not keep up).
    pub dropped_queue_full: u64,
    /// Frames dropped because writing failed (or while waiting to retry).
    pub dropped_write_error: u64,
    /// Byte slices that are not one complete MAVLink frame, refused.
    pub rejected_frames: u64,
    /// Create / write / delete errors.
    pub write_errors: u64,
    /// Files created.
    pub files_opened: u64,
    /// Old files deleted by `keep_files`.
    pub files_deleted: u64,
    /// Successful fsyncs (rotation, shutdown, panic flush).
    pub syncs: u64,
    /// The file being written, if any.
    pub current_file: Option<PathBuf>,
    /// The last error, if any.
    pub last_error: Option<String>,
}

#[derive(Debug, Default)]
struct Counters {
    rx_frames: AtomicU64,
    tx_frames: AtomicU64,
    frames_written: AtomicU64,
    bytes_written: AtomicU64,
    dropped_queue_full: AtomicU64,
    dropped_write_error: AtomicU64,
    rejected_frames: AtomicU64,
    write_errors: AtomicU64,
    files_opened: AtomicU64,
    files_deleted: AtomicU64,
    syncs: AtomicU64,
    current_file: Mutex<Option<PathBuf>>,
    last_error: Mutex<Option<String>>,
}

impl Counters {
    fn snapshot(&self) -> RecorderStats {
        let get = |a: &AtomicU64| a.load(Ordering::Relaxed);
        RecorderStats {
            rx_frames: get(&self.rx_frames),
            tx_frames: get(&self.tx_frames),
            frames_written: get(&self.frames_written),
            bytes_written: get(&self.bytes_written),
            dropped_queue_full: get(&self.dropped_queue_full),
            dropped_write_error: get(&self.dropped_write_error),
            rejected_frames: get(&self.rejected_frames),
            write_errors: get(&self.write_errors),
            files_opened: get(&self.files_opened),
            files_deleted: get(&self.files_deleted),
            syncs: get(&self.syncs),
            current_file: self.current_file.lock().ok().and_then(|g| g.clone()),
            last_error: self.last_error.lock().ok().and_then(|g| g.clone()),
        }
    }

    fn add(a: &AtomicU64, n: u64) {
        a.fetch_add(n, Ordering::Relaxed);
    }

    fn set_error(&self, e: String) {
        if let Ok(mut g) = self.last_error.lock() {
            *g = Some(e);
        }
    }

    fn set_current(&self, p: Option<PathBuf>) {
        if let Ok(mut g) = self.current_file.lock() {
            *g = p;
        }
    }
}

enum Item {
    /// A record to write.
    Frame { t_us: u64, frame: Vec<u8> },
    /// Write and fsync everything queued before this, then answer.
    Flush(std::sync::mpsc::SyncSender<()>),
}

/// The recorders running in this process, for the panic hook (weak: they still end when
/// every handle is dropped).
static RUNNING: Mutex<Vec<mpsc::WeakSender<Item>>> = Mutex::new(Vec::new());

fn register(tx: &mpsc::Sender<Item>) {
    if let Ok(mut running) = RUNNING.lock() {
        running.retain(|w| w.strong_count() > 0);
        running.push(tx.downgrade());
    }
}

/// Ask every running recorder to write and fsync what is queued now, and wait (at most
/// `wait`) until they have. Returns how many confirmed. Never blocks on a lock or a full queue
/// beyond `wait`: it runs in the panic hook, on whatever thread panicked.
pub fn flush_all(wait: Duration) -> usize {
    let deadline = Instant::now() + wait;
    let senders: Vec<mpsc::Sender<Item>> = match RUNNING.try_lock() {
        Ok(running) => running.iter().filter_map(|w| w.upgrade()).collect(),
        Err(_) => return 0,
    };
    let mut answers = Vec::new();
    for tx in senders {
        let (ack_tx, ack_rx) = std::sync::mpsc::sync_channel(1);
        let mut item = Item::Flush(ack_tx);
        loop {
            match tx.try_send(item) {
                Ok(()) => {
                    answers.push(ack_rx);
                    break;
                }
                Err(mpsc::error::TrySendError::Full(back)) if Instant::now() < deadline => {
                    item = back;
                    std::thread::sleep(Duration::from_millis(1));
                }
                Err(_) => break,
            }
        }
    }
    answers
        .iter()
        .filter(|a| {
            a.recv_timeout(deadline.saturating_duration_since(Instant::now()))
                .is_ok()
        })
        .count()
}

/// Install (once) a panic hook that, after the previous hook has printed the panic, gives the
/// running recorders [`PANIC_FLUSH_WAIT`] to write and fsync every frame queued before it. The
/// release build aborts right after the hook, so this is what keeps the tlog whole then.
pub fn install_panic_flush() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            previous(info);
            let n = flush_all(PANIC_FLUSH_WAIT);
            eprintln!("quadposnet: panic: {n} tlog recorder(s) flushed and synced");
        }));
    });
}

/// The callers' side: cheap to clone, never blocks.
#[derive(Debug, Clone)]
pub struct RecorderHandle {
    tx: mpsc::Sender<Item>,
    counters: Arc<Counters>,
}

impl RecorderHandle {
    /// Queue one complete frame with its time (UNIX µs). Returns false when it was dropped
    /// (queue full, recorder gone, or not a frame); the drop is counted.
    pub fn record(&self, dir: Direction, t_us: u64, frame: &[u8]) -> bool {
        match dir {
            Direction::Rx => Counters::add(&self.counters.rx_frames, 1),
            Direction::Tx => Counters::add(&self.counters.tx_frames, 1),
        }
        if !is_complete_frame(frame) {
            Counters::add(&self.counters.rejected_frames, 1);
            return false;
        }
        let item = Item::Frame {
            t_us,
            frame: frame.to_vec(),
        };
        match self.tx.try_send(item) {
            Ok(()) => true,
            Err(_) => {
                Counters::add(&self.counters.dropped_queue_full, 1);
                false
            }
        }
    }

    /// The counters now.
    pub fn stats(&self) -> RecorderStats {
        self.counters.snapshot()
    }
}

/// Start the recorder on a blocking thread of the current tokio runtime. It ends (flushing
/// its file) when every [`RecorderHandle`] is dropped; the join handle yields the final stats.
pub fn spawn_recorder(
    settings: RecorderSettings,
    store: Box<dyn TlogStore>,
) -> (RecorderHandle, tokio::task::JoinHandle<RecorderStats>) {
    let (tx, rx) = mpsc::channel(settings.queue_len.max(1));
    let counters = Arc::new(Counters::default());
    let handle = RecorderHandle {
        tx,
        counters: counters.clone(),
    };
    register(&handle.tx);
    let task = tokio::task::spawn_blocking(move || {
        let mut w = SessionWriter::new(settings, store, counters.clone());
        let mut rx = rx;
        let mut written_at = Instant::now();
        while let Some(item) = rx.blocking_recv() {
            match item {
                Item::Frame { t_us, frame } => w.push(t_us, &frame),
                Item::Flush(done) => {
                    w.write_pending();
                    w.sync();
                    let _ = done.try_send(());
                }
            }
            // write-through, bounded: nothing waits here for more than WRITE_EVERY
            if rx.is_empty() || written_at.elapsed() >= WRITE_EVERY {
                w.write_pending();
                written_at = Instant::now();
            }
        }
        w.close();
        counters.snapshot()
    });
    (handle, task)
}

/// Start a recorder writing to `settings.dir` on disk.
pub fn spawn_dir_recorder(
    settings: RecorderSettings,
) -> (RecorderHandle, tokio::task::JoinHandle<RecorderStats>) {
    let store = Box::new(DirStore::new(settings.dir.clone()));
    spawn_recorder(settings, store)
}

#[cfg(test)]
mod tests;
