//! CSV files through the `csv` crate and serde, floats written at the precision their source carries.
//!
//! A row is a `#[derive(Serialize)]` struct whose field names (with their units) are the
//! header. A float computed from an integer on the wire (milli-g × 0.00980665, degE7 × 1e-7)
//! has no short exact form (`1.1400000000000001`), so each float column says what it holds:
//! [`dp3`] … [`dp7`] round to that many decimals (the wire's resolution or finer) and the
//! shortest form of the rounded value is written (`1.14`); [`f32_wire`] writes a value that
//! was an `f32` on the wire in its shortest `f32` form (`0.1`, not `0.10000000149011612`).
//! `None` is an empty field.

use serde::{Serialize, Serializer};
use std::io::Write;

fn round(x: f64, decimals: i32) -> f64 {
    let k = 10f64.powi(decimals);
    let r = (x * k).round() / k;
    // the rounded value when it is representable; huge values keep theirs
    if r.is_finite() {
        r
    } else {
        x
    }
}

macro_rules! decimals {
    ($($name:ident, $opt:ident, $d:expr;)*) => {$(
        #[doc = concat!("Serialize rounded to ", stringify!($d), " decimals.")]
        pub fn $name<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
            s.serialize_f64(round(*x, $d))
        }
        #[doc = concat!("[`", stringify!($name), "`] of an optional value (`None` = empty).")]
        pub fn $opt<S: Serializer>(x: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
            match x {
                Some(v) => s.serialize_f64(round(*v, $d)),
                None => s.serialize_none(),
            }
        }
    )*};
}

decimals! {
    dp2, opt_dp2, 2;
    dp3, opt_dp3, 3;
    dp4, opt_dp4, 4;
    dp6, opt_dp6, 6;
    dp7, opt_dp7, 7;
}

/// Serialize a value that was an `f32` on the wire in its shortest `f32` form.
pub fn f32_wire<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_f32(*x as f32)
}

/// A CSV writer over `w` whose header comes from the first row's field names.
pub fn writer<W: Write>(w: W) -> csv::Writer<W> {
    csv::WriterBuilder::new().has_headers(true).from_writer(w)
}

/// `rows` as one CSV document: the header from `R`'s field names, then one line per row.
/// With no rows, `header` is written alone (serde cannot name the fields of no value).
pub fn to_string<R: Serialize>(
    header: &[&str],
    rows: impl IntoIterator<Item = R>,
) -> std::io::Result<String> {
    let mut w = writer(Vec::new());
    let mut any = false;
    for r in rows {
        any = true;
        w.serialize(r)?;
    }
    if !any {
        w.write_record(header)?;
    }
    let bytes = w.into_inner().map_err(|e| e.into_error())?;
    String::from_utf8(bytes).map_err(std::io::Error::other)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Serialize)]
    struct Row {
        t_us: u64,
        #[serde(serialize_with = "dp6")]
        acc_mps2: f64,
        #[serde(serialize_with = "dp7")]
        lat_deg: f64,
        #[serde(serialize_with = "f32_wire")]
        roll_rad: f64,
        #[serde(serialize_with = "opt_dp2")]
        hdop: Option<f64>,
    }

    #[test]
    fn floats_are_written_at_their_precision() {
        let rows = [
            Row {
                t_us: 5,
                acc_mps2: 114.0 * 0.01, // 1.1400000000000001
                lat_deg: -353_632_621.0 * 1e-7,
                roll_rad: 0.1f32 as f64,
                hdop: None,
            },
            Row {
                t_us: 6,
                acc_mps2: -1000.0 * crate::mav::decode::MG_TO_MPS2,
                lat_deg: 0.0,
                roll_rad: -2.5,
                hdop: Some(0.79),
            },
        ];
        assert_eq!(format!("{}", 114.0 * 0.01), "1.1400000000000001");
        let text = to_string(&["unused"], rows).unwrap();
        assert_eq!(
            text,
            "t_us,acc_mps2,lat_deg,roll_rad,hdop\n\
             5,1.14,-35.3632621,0.1,\n\
             6,-9.80665,0.0,-2.5,0.79\n"
        );
    }

    #[test]
    fn no_rows_is_the_header_alone() {
        assert_eq!(to_string::<Row>(&["t_us", "x"], []).unwrap(), "t_us,x\n");
    }
}
