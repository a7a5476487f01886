//! Readers: [`TlogReader`] (blocking, an iterator), [`AsyncTlogReader`] and [`DecodedTlog`] (a
//! whole file read once). Both readers hand their chunks to one [`ReadRule`], so the rules of
//! a stream's start (no record in the first [`SNIFF_LEN`] bytes) and of its end (records held
//! for a witness released, a truncated tail counted) are written once.

use super::{TlogDecoder, TlogError, TlogErrorKind, TlogEvent, TlogStats, SNIFF_LEN};
use std::io::Read;
use std::path::{Path, PathBuf};
use tokio::io::{AsyncRead, AsyncReadExt};

/// Size of the chunks the readers read.
const CHUNK_LEN: usize = 64 * 1024;

/// What the reader must do next.
enum Step {
    /// Hand out this event.
    Event(TlogEvent),
    /// Read another chunk ([`ReadRule::pushed`]).
    Read,
    /// The stream is over (or failed before): no more events.
    End,
    /// Fail with this error; the stream is over.
    Fail(TlogError),
}

/// The decoder between a byte source and its events, with the one start and end rule: a
/// stream whose first [`SNIFF_LEN`] bytes (or whole, shorter, content) hold no record is
/// [`TlogErrorKind::NotATlog`]; at end of stream the decoder is finished once, its released
/// events handed out, then the stream ends. Sans-IO: the readers do the reading.
struct ReadRule {
    path: PathBuf,
    dec: TlogDecoder,
    /// Where the reader reads the next chunk.
    chunk: Vec<u8>,
    read_bytes: u64,
    /// End of stream seen and the decoder finished.
    finished: bool,
    /// No more events: ended, or failed.
    done: bool,
}

impl ReadRule {
    fn new(path: PathBuf) -> Self {
        Self {
            path,
            dec: TlogDecoder::new(),
            chunk: vec![0; CHUNK_LEN],
            read_bytes: 0,
            finished: false,
            done: false,
        }
    }

    fn step(&mut self) -> Step {
        if self.done {
            return Step::End;
        }
        if let Some(ev) = self.dec.next_event() {
            return Step::Event(ev);
        }
        let no_record = self.dec.records_seen() == 0;
        if self.finished || (no_record && self.dec.offset() >= SNIFF_LEN) {
            self.done = true;
            if no_record && self.read_bytes > 0 {
                return Step::Fail(TlogError {
                    path: self.path.clone(),
                    offset: 0,
                    kind: TlogErrorKind::NotATlog {
                        scanned: self.read_bytes.min(SNIFF_LEN.max(self.dec.offset())),
                    },
                });
            }
            return Step::End;
        }
        Step::Read
    }

    /// `n` bytes were read into the chunk; none is the end of the stream.
    fn pushed(&mut self, n: usize) {
        if n == 0 {
            self.dec.finish();
            self.finished = true;
        } else {
            self.read_bytes += n as u64;
            self.dec.push(&self.chunk[..n]);
        }
    }

    /// What a read returned.
    fn read(&mut self, read: std::io::Result<usize>) -> Option<TlogError> {
        match read {
            Ok(n) => self.pushed(n),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Some(self.failed(e)),
        }
        None
    }

    /// Reading failed: the stream is over.
    fn failed(&mut self, e: std::io::Error) -> TlogError {
        self.done = true;
        TlogError {
            path: self.path.clone(),
            offset: self.read_bytes,
            kind: e.into(),
        }
    }
}

/// Blocking tlog reader over any [`Read`]; an iterator of events.
///
/// Fails with [`TlogErrorKind::NotATlog`] when the first [`SNIFF_LEN`] bytes (or the whole,
/// shorter, stream) hold no record. After end of stream, [`TlogReader::stats`] holds the
/// counters including a truncated tail.
pub struct TlogReader<R> {
    inner: R,
    rule: ReadRule,
}

impl TlogReader<std::io::BufReader<std::fs::File>> {
    /// Open a file for reading.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, TlogError> {
        let path = path.as_ref();
        let f = std::fs::File::open(path).map_err(|e| TlogError {
            path: path.to_path_buf(),
            offset: 0,
            kind: e.into(),
        })?;
        Ok(Self::new(std::io::BufReader::new(f), path))
    }
}

impl<R: Read> TlogReader<R> {
    /// Wrap a reader; `path` names it in errors.
    pub fn new(inner: R, path: impl Into<PathBuf>) -> Self {
        let rule = ReadRule::new(path.into());
        Self { inner, rule }
    }

    /// Decoder counters so far.
    pub fn stats(&self) -> &TlogStats {
        self.rule.dec.stats()
    }

    /// Bytes read from the underlying reader so far.
    pub fn bytes_read(&self) -> u64 {
        self.rule.read_bytes
    }
}

impl<R: Read> Iterator for TlogReader<R> {
    type Item = Result<TlogEvent, TlogError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            match self.rule.step() {
                Step::Event(ev) => return Some(Ok(ev)),
                Step::End => return None,
                Step::Fail(e) => return Some(Err(e)),
                Step::Read => {
                    let read = self.inner.read(&mut self.rule.chunk);
                    if let Some(e) = self.rule.read(read) {
                        return Some(Err(e));
                    }
                }
            }
        }
    }
}

/// Async tlog reader over any [`AsyncRead`] (same rules as [`TlogReader`]).
pub struct AsyncTlogReader<R> {
    inner: R,
    rule: ReadRule,
}

impl<R: AsyncRead + Unpin> AsyncTlogReader<R> {
    /// Wrap a reader; `path` names it in errors.
    pub fn new(inner: R, path: impl Into<PathBuf>) -> Self {
        let rule = ReadRule::new(path.into());
        Self { inner, rule }
    }

    /// Decoder counters so far.
    pub fn stats(&self) -> &TlogStats {
        self.rule.dec.stats()
    }

    /// The next event, `Ok(None)` at end of stream.
    pub async fn next_event(&mut self) -> Result<Option<TlogEvent>, TlogError> {
        loop {
            match self.rule.step() {
                Step::Event(ev) => return Ok(Some(ev)),
                Step::End => return Ok(None),
                Step::Fail(e) => return Err(e),
                Step::Read => {
                    let read = self.inner.read(&mut self.rule.chunk).await;
                    if let Some(e) = self.rule.read(read) {
                        return Err(e);
                    }
                }
            }
        }
    }
}

/// A whole tlog read and decoded once: its events in file order, the decoder's final counters
/// and the bytes read. The parts of one `replay` (finding the vehicle, the denial check, the
/// replay, the scorer's reference) share it instead of each reading the file again. Memory is
/// about twice the file (one [`TlogEvent`] and its frame bytes a record).
#[derive(Debug, Clone, Default)]
pub struct DecodedTlog {
    /// The file.
    pub path: PathBuf,
    /// Every record, as [`TlogReader`] yields them.
    pub events: Vec<TlogEvent>,
    /// The counters at the end of the file (a truncated tail included).
    pub stats: TlogStats,
    /// Bytes read.
    pub bytes_read: u64,
}

impl DecodedTlog {
    /// Read and decode `path` (the rules and errors of [`TlogReader`]).
    pub fn read(path: impl AsRef<Path>) -> Result<Self, TlogError> {
        let path = path.as_ref();
        let mut reader = TlogReader::open(path)?;
        let mut events: Vec<TlogEvent> = reader.by_ref().collect::<Result<_, _>>()?;
        events.shrink_to_fit();
        Ok(Self {
            path: path.to_path_buf(),
            events,
            stats: reader.stats().clone(),
            bytes_read: reader.bytes_read(),
        })
    }

    /// Record times of the first and the last record (None for a file without records).
    pub fn span_us(&self) -> Option<(u64, u64)> {
        Some((
            self.events.first()?.record().t_us,
            self.events.last()?.record().t_us,
        ))
    }

    /// Seconds from the first to the last record (0 for one record or none).
    pub fn span_s(&self) -> f64 {
        self.span_us()
            .map_or(0.0, |(a, b)| b.saturating_sub(a) as f64 * 1e-6)
    }
}
