//! Writers: records (timestamp + one complete frame) to a blocking or an async writer. Both
//! check and encode through one [`Records`], so their rules and error offsets are the same.

use super::{frame_len, TlogError, TlogErrorKind};
use std::io::Write;
use std::path::PathBuf;
use tokio::io::{AsyncWrite, AsyncWriteExt};

/// Append one record (timestamp + frame bytes) to `out`.
pub fn encode_record(t_us: u64, frame: &[u8], out: &mut Vec<u8>) {
    out.extend_from_slice(&t_us.to_be_bytes());
    out.extend_from_slice(frame);
}

/// True when `frame` is exactly one complete MAVLink v1/v2 frame by its header (length,
/// flags); the CRC is not checked.
pub fn is_complete_frame(frame: &[u8]) -> bool {
    check_frame(frame).is_ok()
}

fn check_frame(frame: &[u8]) -> Result<(), TlogErrorKind> {
    match frame_len(frame) {
        Some(Ok(n)) if n == frame.len() => Ok(()),
        _ => Err(TlogErrorKind::BadFrame(frame.len())),
    }
}

/// What both writers keep: the file's name for errors, the bytes written, the record being
/// written.
struct Records {
    path: PathBuf,
    written: u64,
    buf: Vec<u8>,
}

impl Records {
    fn new(path: PathBuf) -> Self {
        Self {
            path,
            written: 0,
            buf: Vec::with_capacity(512),
        }
    }

    /// The record of `frame` at `t_us`, checked and encoded (write it, then [`Self::wrote`]).
    fn encode(&mut self, t_us: u64, frame: &[u8]) -> Result<&[u8], TlogError> {
        check_frame(frame).map_err(|kind| self.error(kind))?;
        self.buf.clear();
        encode_record(t_us, frame, &mut self.buf);
        Ok(&self.buf)
    }

    /// The encoded record reached the writer.
    fn wrote(&mut self) {
        self.written += self.buf.len() as u64;
    }

    /// An error at the current offset.
    fn error(&self, kind: impl Into<TlogErrorKind>) -> TlogError {
        TlogError {
            path: self.path.clone(),
            offset: self.written,
            kind: kind.into(),
        }
    }
}

/// Blocking tlog writer: records of v1 or v2 frames, as given.
pub struct TlogWriter<W> {
    inner: W,
    records: Records,
}

impl<W: Write> TlogWriter<W> {
    /// Wrap a writer; `path` names it in errors.
    pub fn new(inner: W, path: impl Into<PathBuf>) -> Self {
        Self {
            inner,
            records: Records::new(path.into()),
        }
    }

    /// Write one record. `frame` must be one complete frame (start byte to CRC/signature).
    pub fn write_record(&mut self, t_us: u64, frame: &[u8]) -> Result<(), TlogError> {
        let record = self.records.encode(t_us, frame)?;
        if let Err(e) = self.inner.write_all(record) {
            return Err(self.records.error(e));
        }
        self.records.wrote();
        Ok(())
    }

    /// Bytes written so far.
    pub fn bytes_written(&self) -> u64 {
        self.records.written
    }

    /// Flush the underlying writer.
    pub fn flush(&mut self) -> Result<(), TlogError> {
        self.inner.flush().map_err(|e| self.records.error(e))
    }

    /// The underlying writer.
    pub fn into_inner(self) -> W {
        self.inner
    }
}

/// Async tlog writer (same format as [`TlogWriter`]).
pub struct AsyncTlogWriter<W> {
    /// (The module's tests read it back.)
    pub(super) inner: W,
    records: Records,
}

impl<W: AsyncWrite + Unpin> AsyncTlogWriter<W> {
    /// Wrap a writer; `path` names it in errors.
    pub fn new(inner: W, path: impl Into<PathBuf>) -> Self {
        Self {
            inner,
            records: Records::new(path.into()),
        }
    }

    /// Write one record.
    pub async fn write_record(&mut self, t_us: u64, frame: &[u8]) -> Result<(), TlogError> {
        let record = self.records.encode(t_us, frame)?;
        if let Err(e) = self.inner.write_all(record).await {
            return Err(self.records.error(e));
        }
        self.records.wrote();
        Ok(())
    }

    /// Flush the underlying writer.
    pub async fn flush(&mut self) -> Result<(), TlogError> {
        self.inner.flush().await.map_err(|e| self.records.error(e))
    }
}
