//! Geodesy, once: the Earth radius, standard gravity and the flat-earth conversions between
//! latitude/longitude and north/east metres that the navigator, the scorer and the simulator
//! share.

/// WGS-84 equatorial radius, m.
pub const EARTH_RADIUS_M: f64 = 6_378_137.0;

/// Standard gravity g₀, m/s² (the IMU scales, the simulator and the strapdown baselines).
pub const STANDARD_GRAVITY_MPS2: f64 = 9.806_65;

/// North/east metres from (`lat0_deg`, `lon0_deg`) to (`lat_deg`, `lon_deg`): flat earth,
/// fine over kilometres.
pub fn ne_from_lat_lon(lat0_deg: f64, lon0_deg: f64, lat_deg: f64, lon_deg: f64) -> [f64; 2] {
    [
        (lat_deg - lat0_deg).to_radians() * EARTH_RADIUS_M,
        (lon_deg - lon0_deg).to_radians() * EARTH_RADIUS_M * lat0_deg.to_radians().cos(),
    ]
}

/// The latitude/longitude `ne_m` north/east of (`lat0_deg`, `lon0_deg`); the inverse of
/// [`ne_from_lat_lon`].
pub fn lat_lon_from_ne(lat0_deg: f64, lon0_deg: f64, ne_m: [f64; 2]) -> (f64, f64) {
    (
        lat0_deg + (ne_m[0] / EARTH_RADIUS_M).to_degrees(),
        lon0_deg + (ne_m[1] / (EARTH_RADIUS_M * lat0_deg.to_radians().cos())).to_degrees(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_two_conversions_are_inverse_and_metric() {
        let (lat0, lon0) = (-35.363261, 149.165230);
        let (lat, lon) = lat_lon_from_ne(lat0, lon0, [120.0, -45.0]);
        let ne = ne_from_lat_lon(lat0, lon0, lat, lon);
        assert!(
            (ne[0] - 120.0).abs() < 1e-6 && (ne[1] + 45.0).abs() < 1e-6,
            "{ne:?}"
        );
        // one degree of latitude is about 111.3 km
        let d = ne_from_lat_lon(0.0, 0.0, 1.0, 0.0)[0];
        assert!((d - 111_319.5).abs() < 1.0, "{d}");
    }
}
