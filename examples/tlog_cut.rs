//! Cut a time window out of a tlog, byte for byte (whole records only): how the fixtures in
//! `tests/data/` were made.
//!
//! Usage: `cargo run --example tlog_cut -- IN.tlog OUT.tlog FROM_S TO_S`, seconds from the
//! first record. Prints the byte range copied and what it holds.

use quadposnet::io::tlog::TlogReader;
use std::io::{Read, Seek, SeekFrom, Write};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 5 {
        eprintln!("usage: tlog_cut IN.tlog OUT.tlog FROM_S TO_S");
        std::process::exit(2);
    }
    let (from_s, to_s): (f64, f64) = (args[3].parse()?, args[4].parse()?);
    let mut t0 = None;
    let (mut start, mut end, mut n, mut v1) = (None, 0u64, 0u64, 0u64);
    for ev in TlogReader::open(&args[1])? {
        let r = ev?.record().clone();
        let t0 = *t0.get_or_insert(r.t_us);
        let s = (r.t_us - t0) as f64 * 1e-6;
        if s >= from_s && s < to_s {
            start.get_or_insert(r.offset);
            end = r.offset + 8 + r.frame.bytes.len() as u64;
            n += 1;
            v1 += u64::from(r.frame.bytes[0] == 0xFE);
        }
    }
    let start = start.ok_or("no records in that window")?;
    let mut f = std::fs::File::open(&args[1])?;
    f.seek(SeekFrom::Start(start))?;
    let mut buf = vec![0; (end - start) as usize];
    f.read_exact(&mut buf)?;
    std::fs::File::create(&args[2])?.write_all(&buf)?;
    println!(
        "{}: bytes {start}..{end} ({} bytes), {n} records ({v1} v1), {from_s}..{to_s} s",
        args[1],
        end - start
    );
    Ok(())
}
