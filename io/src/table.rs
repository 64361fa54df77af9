//! Comma-separated tables with a header row: the one reader of `timeseries.csv`, of the tables
//! of `spherojam collect` and of any table a user hands the fit and plot commands; and the
//! codec of the time series (header `name [unit],...`, one row of `{:e}` numbers per sample).
//!
//! Header cells are `name` or `name [unit]`; cells are trimmed. A row whose field count
//! differs from the header's is an error naming the file and line, except a malformed last
//! line with [`LastLine::MayBePartial`] (a run still writing), which is left out.

use crate::error::IoError;
use spherojam_core::Sample;
use std::io::Write;
use std::path::{Path, PathBuf};

/// File name of a run's time series.
pub const TIMESERIES: &str = "timeseries.csv";

/// What to do with a malformed last line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LastLine {
    /// An error, like any other malformed line (a finished file).
    Strict,
    /// Left out (a file that another process may be appending to).
    MayBePartial,
}

/// A table read as text, with its column names and units.
#[derive(Clone, Debug)]
pub struct Table {
    path: PathBuf,
    names: Vec<String>,
    units: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    /// Reads and parses `path`.
    pub fn read(path: &Path, last: LastLine) -> Result<Table, IoError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| IoError::Read { path: path.to_path_buf(), source })?;
        Table::parse(&text, path, last)
    }

    /// Parses `text`; `path` names the file in errors.
    pub fn parse(text: &str, path: &Path, last: LastLine) -> Result<Table, IoError> {
        let mut lines = text.lines();
        let header = lines
            .next()
            .filter(|h| !h.trim().is_empty())
            .ok_or_else(|| IoError::Format(format!("{}: empty file, no header", path.display())))?;
        let (mut names, mut units) = (Vec::new(), Vec::new());
        for h in header.split(',').map(str::trim) {
            let (n, u) = h.split_once(" [").unwrap_or((h, ""));
            names.push(n.trim().to_string());
            units.push(u.trim_end_matches(']').trim().to_string());
        }
        let body: Vec<(usize, &str)> =
            lines.enumerate().filter(|(_, l)| !l.trim().is_empty()).collect();
        let mut rows = Vec::with_capacity(body.len());
        for (k, &(line, l)) in body.iter().enumerate() {
            let row: Vec<String> = l.split(',').map(|s| s.trim().to_string()).collect();
            if row.len() == names.len() {
                rows.push(row);
                continue;
            }
            if last == LastLine::MayBePartial && k + 1 == body.len() && k > 0 {
                break;
            }
            return Err(IoError::Format(format!(
                "{}: line {} has {} fields, the header {}",
                path.display(),
                line + 2,
                row.len(),
                names.len()
            )));
        }
        Ok(Table { path: path.to_path_buf(), names, units, rows })
    }

    /// The file the table was read from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Column names, without units.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Units of the columns (empty where the header gives none).
    pub fn units(&self) -> &[String] {
        &self.units
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// Index of column `name`.
    pub fn index(&self, name: &str) -> Result<usize, IoError> {
        self.names
            .iter()
            .position(|n| n == name)
            .ok_or_else(|| IoError::Format(format!("{}: no column `{name}`", self.path.display())))
    }

    /// A text column.
    pub fn text(&self, name: &str) -> Result<Vec<&str>, IoError> {
        let c = self.index(name)?;
        Ok(self.rows.iter().map(|r| r[c].as_str()).collect())
    }

    /// A numeric column, NaN for cells that are not numbers (such as `NaN` or an empty cell).
    pub fn num(&self, name: &str) -> Result<Vec<f64>, IoError> {
        let c = self.index(name)?;
        Ok(self.rows.iter().map(|r| r[c].parse::<f64>().unwrap_or(f64::NAN)).collect())
    }

    /// Keeps the rows whose cell in column `c` passes `keep`.
    pub fn retain(&mut self, c: usize, mut keep: impl FnMut(&str) -> bool) {
        self.rows.retain(|r| keep(&r[c]));
    }

    /// Every cell as a number; a cell that is not one is an error naming its line, or with
    /// [`LastLine::MayBePartial`] ends the table there if it is in the last row.
    pub fn numeric(&self, last: LastLine) -> Result<Vec<Vec<f64>>, IoError> {
        let mut out = Vec::with_capacity(self.rows.len());
        for (k, r) in self.rows.iter().enumerate() {
            match r.iter().map(|x| x.parse::<f64>().map_err(|e| (x, e))).collect() {
                Ok(row) => out.push(row),
                Err(_) if last == LastLine::MayBePartial && k + 1 == self.rows.len() && k > 0 => {
                    break;
                }
                Err((x, e)) => {
                    return Err(IoError::Format(format!(
                        "{}: row {}: `{x}`: {e}",
                        self.path.display(),
                        k + 1
                    )));
                }
            }
        }
        Ok(out)
    }
}

/// A run's time series: the columns of [`Sample::COLUMNS`] (at least), as numbers.
#[derive(Clone, Debug)]
pub struct TimeSeries {
    /// Column names, without units.
    pub names: Vec<String>,
    /// Units of the columns.
    pub units: Vec<String>,
    /// One row per sample.
    pub rows: Vec<Vec<f64>>,
}

impl TimeSeries {
    /// Reads `timeseries.csv`, checking that every column the engine writes is there and that
    /// every cell is a number; errors call the file a corrupt time series.
    pub fn read(path: &Path, last: LastLine) -> Result<TimeSeries, IoError> {
        let corrupt = |e: IoError| IoError::Format(format!("{e} (corrupt time series)"));
        let t = Table::read(path, last).map_err(|e| match e {
            IoError::Format(_) => corrupt(e),
            e => e,
        })?;
        if let Some((missing, _)) = Sample::COLUMNS.iter().find(|(n, _)| t.index(n).is_err()) {
            return Err(IoError::Format(format!(
                "{}: not a spherojam time series (no column `{missing}`); point to a run directory's timeseries.csv",
                path.display()
            )));
        }
        let rows = t.numeric(last).map_err(corrupt)?;
        Ok(TimeSeries { names: t.names, units: t.units, rows })
    }

    /// Index of column `name`.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// Column `name` (which [`TimeSeries::read`] checked for the engine's columns) on the
    /// selected rows.
    pub fn column(&self, name: &str, rows: &[usize]) -> Vec<f64> {
        let c = self.index(name).expect("TimeSeries::read checked every column the engine writes");
        rows.iter().map(|&r| self.rows[r][c]).collect()
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// Writes the header line of a time series.
    pub fn write_header(w: &mut impl Write) -> std::io::Result<()> {
        let header: Vec<String> =
            Sample::COLUMNS.iter().map(|(n, u)| format!("{n} [{u}]")).collect();
        writeln!(w, "{}", header.join(","))
    }

    /// Writes one sample as a row (every value in `{:e}`, which reads back to the same bits).
    pub fn write_row(w: &mut impl Write, s: &Sample) -> std::io::Result<()> {
        let row: Vec<String> = s.values().iter().map(|v| format!("{v:e}")).collect();
        writeln!(w, "{}", row.join(","))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Units are split off the names; a short last line is an error for a finished file and
    /// left out for one being written; a short line elsewhere is always an error.
    #[test]
    fn tables_parse_units_and_partial_last_lines() {
        let p = Path::new("t.csv");
        let t = Table::parse("a [s], b\n1,2\n3,4\n5\n", p, LastLine::MayBePartial).unwrap();
        assert_eq!(t.names(), ["a", "b"]);
        assert_eq!(t.units(), ["s", ""]);
        assert_eq!(t.num("b").unwrap(), [2.0, 4.0]);
        let e = Table::parse("a,b\n1,2\n5\n", p, LastLine::Strict).unwrap_err().to_string();
        assert_eq!(e, "t.csv: line 3 has 1 fields, the header 2");
        assert!(Table::parse("a,b\n5\n1,2\n", p, LastLine::MayBePartial).is_err());
        assert!(t.index("c").unwrap_err().to_string().contains("no column `c`"));
        let t = Table::parse("a,b\n1,x\n", p, LastLine::Strict).unwrap();
        assert!(t.num("b").unwrap()[0].is_nan());
        assert!(t.numeric(LastLine::Strict).unwrap_err().to_string().contains("`x`"));
    }

    /// A written time series reads back with the same bits.
    #[test]
    fn time_series_round_trip_is_exact() {
        let s = Sample { time: 0.1 + 0.2, strain: 1.0 / 3.0, ..Sample::default() };
        let mut out = Vec::new();
        TimeSeries::write_header(&mut out).unwrap();
        TimeSeries::write_row(&mut out, &s).unwrap();
        let dir = std::env::temp_dir().join(format!("spherojam-io-ts-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(TIMESERIES);
        std::fs::write(&path, &out).unwrap();
        let ts = TimeSeries::read(&path, LastLine::Strict).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(ts.rows.len(), 1);
        for (a, b) in ts.rows[0].iter().zip(s.values()) {
            assert!(a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()));
        }
    }
}
