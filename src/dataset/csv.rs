//! A small numeric CSV reader whose errors name the file and line.
//!
//! The datasets are plain comma-separated numbers under one header row. Headers are matched
//! after trimming spaces (ANSFL headers have leading spaces).

use std::path::{Path, PathBuf};

use super::DatasetError;

/// A numeric table: the header names and rows of parsed values with their 1-based line numbers.
#[derive(Debug, Clone)]
pub struct Table {
    /// The file it came from (for error messages).
    pub path: PathBuf,
    /// Trimmed column names.
    pub header: Vec<String>,
    /// Rows of values, all of header length.
    pub rows: Vec<Vec<f64>>,
    /// Line number (1-based, header = 1) of each row.
    pub lines: Vec<usize>,
}

impl Table {
    /// Index of a column by name (trimmed, exact).
    pub fn col(&self, name: &str) -> Result<usize, DatasetError> {
        self.header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| DatasetError::BadFile {
                path: self.path.clone(),
                msg: format!("missing column {name:?} (have {:?})", self.header),
            })
    }
    /// Indices of several columns.
    pub fn cols<const N: usize>(&self, names: [&str; N]) -> Result<[usize; N], DatasetError> {
        let mut out = [0; N];
        for (o, n) in out.iter_mut().zip(names) {
            *o = self.col(n)?;
        }
        Ok(out)
    }
    /// An error about row `i` of this table.
    pub fn row_error(&self, i: usize, msg: impl Into<String>) -> DatasetError {
        DatasetError::BadRow {
            path: self.path.clone(),
            line: self.lines.get(i).copied().unwrap_or(0),
            msg: msg.into(),
        }
    }
}

/// Reads a numeric CSV file. Blank lines are skipped; any other row that does not hold exactly
/// one finite number per header column is an error naming the file and line.
pub fn read_table(path: &Path) -> Result<Table, DatasetError> {
    let text = std::fs::read_to_string(path).map_err(|source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_table(path, &text)
}

/// Parses CSV text as [`read_table`] does (`path` only names the source in errors).
pub fn parse_table(path: &Path, text: &str) -> Result<Table, DatasetError> {
    let mut lines = text.lines().enumerate();
    let header: Vec<String> = loop {
        match lines.next() {
            Some((_, l)) if l.trim().is_empty() => continue,
            Some((_, l)) => break l.split(',').map(|h| h.trim().to_string()).collect(),
            None => {
                return Err(DatasetError::BadFile {
                    path: path.to_path_buf(),
                    msg: "empty file (no header)".into(),
                })
            }
        }
    };
    let mut rows = Vec::new();
    let mut line_nos = Vec::new();
    for (i, l) in lines {
        let line = i + 1;
        let l = l.trim_end_matches('\r');
        if l.trim().is_empty() {
            continue;
        }
        let mut row = Vec::with_capacity(header.len());
        for (k, field) in l.split(',').enumerate() {
            let f = field.trim();
            let v: f64 = f.parse().map_err(|_| DatasetError::BadRow {
                path: path.to_path_buf(),
                line,
                msg: format!(
                    "column {} ({:?}): not a number: {f:?}",
                    k + 1,
                    header.get(k).map(String::as_str).unwrap_or("?")
                ),
            })?;
            if !v.is_finite() {
                return Err(DatasetError::BadRow {
                    path: path.to_path_buf(),
                    line,
                    msg: format!("column {} is not finite: {f:?}", k + 1),
                });
            }
            row.push(v);
        }
        if row.len() != header.len() {
            return Err(DatasetError::BadRow {
                path: path.to_path_buf(),
                line,
                msg: format!("{} fields, header has {}", row.len(), header.len()),
            });
        }
        rows.push(row);
        line_nos.push(line);
    }
    Ok(Table {
        path: path.to_path_buf(),
        header,
        rows,
        lines: line_nos,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_number_names_file_and_line() {
        let e = parse_table(Path::new("x.csv"), "a,b\n1,2\n3,zz\n").unwrap_err();
        let s = e.to_string();
        assert!(s.starts_with("x.csv:3:"), "{s}");
        assert!(s.contains("zz"), "{s}");
    }

    #[test]
    fn wrong_field_count_is_an_error() {
        let e = parse_table(Path::new("y.csv"), "a,b\n1,2\n\n3\n").unwrap_err();
        assert!(e.to_string().starts_with("y.csv:4:"), "{e}");
    }

    #[test]
    fn trims_headers_and_skips_blank_lines() {
        let t = parse_table(Path::new("z.csv"), "time, compass\n0,1\n\n0.1,2\n").unwrap();
        assert_eq!(t.col("compass").unwrap(), 1);
        assert_eq!(t.rows.len(), 2);
        assert_eq!(t.lines, vec![2, 4]);
    }
}
