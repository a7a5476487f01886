//! The session recorder: rotation, retention, file contents, and failing or stalled disks that
//! must never block the sender (frames are dropped and counted instead).

use mavlink::dialects::ardupilotmega::{MavMessage, HEARTBEAT_DATA, RAW_IMU_DATA};
use quadposnet::io::recorder::{
    flush_all, install_panic_flush, is_session_file, spawn_dir_recorder, spawn_recorder, Direction,
    RecorderHandle, RecorderSettings, RecorderStats, TlogFile, TlogStore,
};
use quadposnet::io::tlog::{TlogEvent, TlogReader};
use quadposnet::mav::frame::encode_v2;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

const T0: u64 = 1_797_059_811_822_912; // 2026-12-12T07:16:51Z

fn frame(i: u32) -> Vec<u8> {
    let msg = if i.is_multiple_of(5) {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())
    } else {
        MavMessage::RAW_IMU(RAW_IMU_DATA {
            time_usec: i as u64 * 10_000,
            zacc: -1000,
            ..Default::default()
        })
    };
    encode_v2(1, 1, i as u8, &msg)
}

fn settings(dir: &Path, max_file_bytes: u64, keep_files: u32) -> RecorderSettings {
    RecorderSettings {
        dir: dir.to_path_buf(),
        max_file_bytes,
        keep_files,
        queue_len: 100_000,
    }
}

fn session_files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| is_session_file(p))
        .collect();
    v.sort();
    v
}

async fn record_n(s: RecorderSettings, n: u32, t_step_us: u64) -> RecorderStats {
    let (h, task) = spawn_dir_recorder(s);
    for i in 0..n {
        let dir = if i % 2 == 0 {
            Direction::Rx
        } else {
            Direction::Tx
        };
        assert!(h.record(dir, T0 + i as u64 * t_step_us, &frame(i)));
    }
    drop(h);
    task.await.unwrap()
}

#[tokio::test]
async fn records_everything_and_rotates_by_size() {
    let dir = tempfile::tempdir().unwrap();
    let rec_dir = dir.path().join("tlogs"); // created by the recorder
    let stats = record_n(settings(&rec_dir, 4000, 0), 500, 20_000).await;
    assert_eq!(stats.frames_written, 500);
    assert_eq!((stats.rx_frames, stats.tx_frames), (250, 250));
    assert_eq!(stats.dropped_queue_full + stats.dropped_write_error, 0);
    assert_eq!(stats.write_errors, 0);
    let files = session_files(&rec_dir);
    assert!(files.len() > 3, "{files:?}");
    assert_eq!(files.len() as u64, stats.files_opened);
    // every file is under the limit, a valid tlog, and together they hold every frame in order
    let mut i = 0u32;
    for f in &files {
        assert!(
            std::fs::metadata(f).unwrap().len() <= 4000,
            "{}",
            f.display()
        );
        for ev in TlogReader::open(f).unwrap() {
            let TlogEvent::Record(r) = ev.unwrap() else {
                panic!("unknown frame")
            };
            assert_eq!(r.t_us, T0 + i as u64 * 20_000);
            assert_eq!(r.frame.bytes, frame(i));
            i += 1;
        }
    }
    assert_eq!(i, 500);
    // names: a sequence number from 1, then the first record's UTC time
    assert_eq!(
        files[0].file_name().unwrap().to_str().unwrap(),
        "quadposnet-000001-20261212-071651.tlog"
    );
}

#[tokio::test]
async fn keeps_only_the_newest_files() {
    let dir = tempfile::tempdir().unwrap();
    // 1 s between frames so names differ; plus an unrelated file that must survive
    std::fs::write(dir.path().join("notes.tlog"), b"mine").unwrap();
    let stats = record_n(settings(dir.path(), 500, 3), 200, 1_000_000).await;
    let files = session_files(dir.path());
    assert_eq!(files.len(), 3, "{files:?}");
    assert_eq!(stats.files_deleted + 3, stats.files_opened);
    assert!(dir.path().join("notes.tlog").exists());
    // the survivors are the last three: the newest holds the last frame
    let last = TlogReader::open(files.last().unwrap())
        .unwrap()
        .map(|e| e.unwrap().record().t_us)
        .last();
    assert_eq!(last, Some(T0 + 199 * 1_000_000));
}

#[tokio::test]
async fn same_second_rotation_gets_consecutive_sequence_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let stats = record_n(settings(dir.path(), 300, 0), 40, 10).await;
    let names: Vec<String> = session_files(dir.path())
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().to_string())
        .collect();
    assert!(names.len() >= 3, "{names:?}");
    for (k, n) in names.iter().enumerate() {
        assert_eq!(*n, format!("quadposnet-{:06}-20261212-071651.tlog", k + 1));
    }
    assert_eq!(stats.frames_written, 40);
}

#[tokio::test]
async fn a_stale_clock_never_prunes_the_current_session() {
    // Files of earlier boots, named with later times than this boot's stale clock (a Pi
    // without an RTC): an older version's names and numbered ones.
    let dir = tempfile::tempdir().unwrap();
    let old = [
        "quadposnet-20261212-071651.tlog",
        "quadposnet-20261212-081651-1.tlog",
        "quadposnet-000041-20271212-071651.tlog",
        "quadposnet-000042-20281212-071651.tlog",
    ];
    for n in old {
        std::fs::write(dir.path().join(n), b"").unwrap();
    }
    // this boot's clock says 2001; the session rotates through 6 files, keep 3
    const STALE: u64 = 1_000_000_000_000_000; // 2001-09-09
    let s = settings(dir.path(), 500, 3);
    let (h, task) = spawn_dir_recorder(s);
    for i in 0..80u32 {
        assert!(h.record(Direction::Rx, STALE + i as u64 * 1_000_000, &frame(i)));
    }
    drop(h);
    let stats = task.await.unwrap();
    assert!(stats.files_opened >= 4, "{stats:?}");
    let names: Vec<String> = session_files(dir.path())
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().to_string())
        .collect();
    // the survivors are this session's newest three, numbered after the earlier boots'
    assert_eq!(names.len(), 3, "{names:?}");
    let last = 42 + stats.files_opened;
    for (k, n) in names.iter().enumerate() {
        let seq = last - 2 + k as u64;
        assert!(
            n.starts_with(&format!("quadposnet-{seq:06}-2001")),
            "{names:?}"
        );
    }
    for n in old {
        assert!(!dir.path().join(n).exists(), "{n} survived");
    }
    // the last frame is in the newest file
    let newest = TlogReader::open(dir.path().join(names.last().unwrap()))
        .unwrap()
        .map(|e| e.unwrap().record().t_us)
        .last();
    assert_eq!(newest, Some(STALE + 79 * 1_000_000));
}

#[tokio::test]
async fn unwritable_directory_is_counted_not_fatal() {
    // /proc does not allow creating directories, even for root
    let s = settings(Path::new("/proc/quadposnet-test/tlogs"), 1 << 20, 5);
    let (h, task) = spawn_dir_recorder(s);
    for i in 0..200 {
        h.record(Direction::Rx, T0 + i as u64, &frame(i));
    }
    let live = h.stats();
    assert_eq!(live.rx_frames, 200);
    drop(h);
    let stats = task.await.unwrap();
    assert_eq!(stats.frames_written, 0);
    assert_eq!(stats.dropped_write_error + stats.dropped_queue_full, 200);
    assert!(stats.write_errors >= 1);
    let err = stats.last_error.unwrap();
    assert!(err.contains("/proc/quadposnet-test/tlogs"), "{err}");
}

/// A store whose files live in memory and fail after `capacity` bytes (a disk filling up), or
/// open /dev/full.
#[derive(Clone)]
struct FlakyStore {
    capacity: usize,
    written: Arc<Mutex<Vec<u8>>>,
    dev_full: bool,
}

struct FlakyFile {
    capacity: usize,
    written: Arc<Mutex<Vec<u8>>>,
}

impl Write for FlakyFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let mut w = self.written.lock().unwrap();
        let room = self.capacity.saturating_sub(w.len());
        if room == 0 {
            return Err(std::io::Error::new(
                std::io::ErrorKind::StorageFull,
                "no space left on device",
            ));
        }
        let n = room.min(buf.len());
        w.extend_from_slice(&buf[..n]);
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl TlogFile for FlakyFile {
    fn sync(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl TlogStore for FlakyStore {
    fn create(&mut self, _name: &str) -> std::io::Result<Box<dyn TlogFile>> {
        if self.dev_full {
            let f = std::fs::OpenOptions::new().write(true).open("/dev/full")?;
            return Ok(Box::new(f));
        }
        Ok(Box::new(FlakyFile {
            capacity: self.capacity,
            written: self.written.clone(),
        }))
    }
    fn list(&mut self) -> std::io::Result<Vec<String>> {
        Ok(Vec::new())
    }
    fn remove(&mut self, _name: &str) -> std::io::Result<()> {
        Ok(())
    }
    fn path_of(&self, name: &str) -> PathBuf {
        PathBuf::from("/flaky").join(name)
    }
}

#[tokio::test]
async fn disk_filling_up_drops_and_counts_frames() {
    let store = FlakyStore {
        capacity: 2000,
        written: Arc::new(Mutex::new(Vec::new())),
        dev_full: false,
    };
    let written = store.written.clone();
    let (h, task) = spawn_recorder(
        RecorderSettings {
            queue_len: 10_000,
            ..RecorderSettings::default()
        },
        Box::new(store),
    );
    for i in 0..300 {
        h.record(Direction::Rx, T0 + i as u64 * 1000, &frame(i));
    }
    drop(h);
    let stats = task.await.unwrap();
    assert!(stats.write_errors >= 1);
    assert!(stats.dropped_write_error > 0);
    assert_eq!(
        stats.frames_written + stats.dropped_write_error + stats.dropped_queue_full,
        300
    );
    assert!(stats
        .last_error
        .as_deref()
        .unwrap()
        .contains("no space left"));
    // everything counted as written is on the disk, readable as a tlog (a failed write may
    // have left some of its records and a truncated tail: counted as dropped, conservatively)
    let bytes = written.lock().unwrap().clone();
    let n = TlogReader::new(&bytes[..], "flaky")
        .inspect(|e| assert!(e.is_ok()))
        .count() as u64;
    assert!(n >= stats.frames_written && n < 300, "{n} {stats:?}");
}

#[tokio::test]
async fn dev_full_is_reported() {
    if !Path::new("/dev/full").exists() {
        eprintln!("SKIPPED: /dev/full missing");
        return;
    }
    let store = FlakyStore {
        capacity: 0,
        written: Arc::new(Mutex::new(Vec::new())),
        dev_full: true,
    };
    let (h, task) = spawn_recorder(RecorderSettings::default(), Box::new(store));
    for i in 0..50 {
        h.record(Direction::Tx, T0 + i as u64, &frame(i));
    }
    drop(h);
    let stats = task.await.unwrap();
    assert_eq!(stats.frames_written, 0);
    assert_eq!(stats.dropped_write_error + stats.dropped_queue_full, 50);
    assert!(stats.write_errors >= 1);
}

/// A disk that hangs: writes block until released. Callers must not notice.
struct StalledStore {
    gate: Arc<(Mutex<bool>, std::sync::Condvar)>,
}

struct StalledFile {
    gate: Arc<(Mutex<bool>, std::sync::Condvar)>,
}

impl Write for StalledFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let (m, c) = &*self.gate;
        let mut open = m.lock().unwrap();
        while !*open {
            open = c.wait(open).unwrap();
        }
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl TlogFile for StalledFile {
    fn sync(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl TlogStore for StalledStore {
    fn create(&mut self, _name: &str) -> std::io::Result<Box<dyn TlogFile>> {
        Ok(Box::new(StalledFile {
            gate: self.gate.clone(),
        }))
    }
    fn list(&mut self) -> std::io::Result<Vec<String>> {
        Ok(Vec::new())
    }
    fn remove(&mut self, _name: &str) -> std::io::Result<()> {
        Ok(())
    }
    fn path_of(&self, name: &str) -> PathBuf {
        PathBuf::from("/stalled").join(name)
    }
}

#[tokio::test]
async fn stalled_disk_never_blocks_the_sender() {
    let gate = Arc::new((Mutex::new(false), std::sync::Condvar::new()));
    let (h, task) = spawn_recorder(
        RecorderSettings {
            queue_len: 8,
            ..RecorderSettings::default()
        },
        Box::new(StalledStore { gate: gate.clone() }),
    );
    // the writer is stuck in its first write; all 5000 calls still return
    let mut accepted = 0u64;
    for i in 0..5000 {
        accepted += u64::from(h.record(Direction::Rx, T0 + i as u64 * 100, &frame(i)));
    }
    let live = h.stats();
    assert_eq!(live.dropped_queue_full, 5000 - accepted);
    assert!(
        live.dropped_queue_full >= 5000 - 8 - 64 * 1024 / 20,
        "{live:?}"
    );
    // the disk comes back: what was queued is written
    {
        let (m, c) = &*gate;
        *m.lock().unwrap() = true;
        c.notify_all();
    }
    drop(h);
    let stats = task.await.unwrap();
    assert_eq!(stats.frames_written, accepted);
    assert_eq!(stats.frames_written + stats.dropped_queue_full, 5000);
}

#[tokio::test]
async fn non_frames_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (h, task) = spawn_dir_recorder(settings(dir.path(), 1 << 20, 0));
    assert!(!h.record(Direction::Rx, T0, &[0xFD, 9, 0]));
    assert!(!h.record(Direction::Rx, T0, b"hello"));
    assert!(h.record(Direction::Rx, T0, &frame(1)));
    drop(h);
    let stats = task.await.unwrap();
    assert_eq!((stats.rejected_frames, stats.frames_written), (2, 1));
}

/// One in-memory file: its bytes and how many of them the last fsync covered.
#[derive(Default)]
struct MemFile {
    bytes: Vec<u8>,
    synced_len: usize,
    syncs: u32,
}

/// A store of in-memory files that remembers what was fsynced; each write takes `write_delay`
/// (a slow card).
#[derive(Clone, Default)]
struct SyncStore {
    files: Arc<Mutex<Vec<MemFile>>>,
    write_delay: std::time::Duration,
}

struct SyncFile {
    files: Arc<Mutex<Vec<MemFile>>>,
    index: usize,
    write_delay: std::time::Duration,
}

impl Write for SyncFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        std::thread::sleep(self.write_delay);
        self.files.lock().unwrap()[self.index]
            .bytes
            .extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl TlogFile for SyncFile {
    fn sync(&mut self) -> std::io::Result<()> {
        let mut files = self.files.lock().unwrap();
        let f = &mut files[self.index];
        f.synced_len = f.bytes.len();
        f.syncs += 1;
        Ok(())
    }
}

impl TlogStore for SyncStore {
    fn create(&mut self, _name: &str) -> std::io::Result<Box<dyn TlogFile>> {
        let mut files = self.files.lock().unwrap();
        files.push(MemFile::default());
        Ok(Box::new(SyncFile {
            files: self.files.clone(),
            index: files.len() - 1,
            write_delay: self.write_delay,
        }))
    }
    fn list(&mut self) -> std::io::Result<Vec<String>> {
        Ok(Vec::new())
    }
    fn remove(&mut self, _name: &str) -> std::io::Result<()> {
        Ok(())
    }
    fn path_of(&self, name: &str) -> PathBuf {
        PathBuf::from("/mem").join(name)
    }
}

/// (bytes, fsynced bytes, fsyncs) of each file.
fn sync_state(store: &SyncStore) -> Vec<(usize, usize, u32)> {
    let files = store.files.lock().unwrap();
    files
        .iter()
        .map(|f| (f.bytes.len(), f.synced_len, f.syncs))
        .collect()
}

#[tokio::test]
async fn every_file_is_fsynced_whole_on_rotation_and_at_shutdown() {
    let store = SyncStore::default();
    let (h, task) = spawn_recorder(
        RecorderSettings {
            max_file_bytes: 4000,
            ..RecorderSettings::default()
        },
        Box::new(store.clone()),
    );
    for i in 0..500 {
        assert!(h.record(Direction::Rx, T0 + i as u64 * 20_000, &frame(i)));
    }
    drop(h);
    let stats = task.await.unwrap();
    assert_eq!(stats.frames_written, 500);
    let files = sync_state(&store);
    assert!(files.len() > 3, "{files:?}");
    for (bytes, synced, syncs) in &files {
        // the fsync came after the file's last byte: rotation and shutdown sync
        assert_eq!((synced, *syncs), (bytes, 1), "{files:?}");
    }
    assert_eq!(stats.syncs, files.len() as u64);
}

/// A recorder on a slow card (30 ms a write) with `n` frames queued: the store, the handle,
/// the task and the bytes the frames make as records.
fn slow_card_with(
    n: u32,
) -> (
    SyncStore,
    RecorderHandle,
    tokio::task::JoinHandle<RecorderStats>,
    usize,
) {
    let store = SyncStore {
        write_delay: std::time::Duration::from_millis(30),
        ..SyncStore::default()
    };
    let (h, task) = spawn_recorder(RecorderSettings::default(), Box::new(store.clone()));
    let mut want = 0;
    for i in 0..n {
        assert!(h.record(Direction::Rx, T0 + i as u64 * 5_000, &frame(i)));
        want += 8 + frame(i).len();
    }
    (store, h, task, want)
}

#[tokio::test]
async fn a_flush_writes_and_fsyncs_everything_queued_before_it() {
    // a slow card: what is queued is still in this process when the flush is asked for
    let (store, h, task, want) = slow_card_with(300);
    let before = sync_state(&store);
    assert!(
        before.iter().map(|f| f.1).sum::<usize>() < want,
        "nothing should be synced yet: {before:?}"
    );
    let confirmed = tokio::task::spawn_blocking(|| flush_all(std::time::Duration::from_secs(10)))
        .await
        .unwrap();
    assert!(confirmed >= 1);
    let after = sync_state(&store);
    assert_eq!(after.len(), 1, "{after:?}");
    assert_eq!((after[0].0, after[0].1), (want, want), "{after:?}");
    drop(h);
    assert_eq!(task.await.unwrap().frames_written, 300);
}

#[tokio::test]
async fn the_panic_hook_fsyncs_what_was_queued_before_the_panic() {
    // the daemon's hook; with panic = "abort" the process ends right after it
    install_panic_flush();
    let (store, h, task, want) = slow_card_with(100);
    let panicked = std::thread::spawn(|| panic!("a bug in the engine (test)")).join();
    assert!(panicked.is_err());
    // the hook returned: everything queued before the panic is written and fsynced
    let after = sync_state(&store);
    assert_eq!(after.len(), 1, "{after:?}");
    assert_eq!((after[0].0, after[0].1), (want, want), "{after:?}");
    drop(h);
    task.await.unwrap();
}
