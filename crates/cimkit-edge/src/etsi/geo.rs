//! The site's frame against WGS84: ETSI messages carry latitude and longitude (and offsets east
//! and north of them), cimkit's environment model a flat frame in metres. A site's frame is
//! either the map's own projection (UTM, from the map's `georeference`, exact to millimetres) or
//! a local tangent plane at a reference position with the frame's x axis turned by an
//! orientation (for maps without a georeference; exact through ECEF).

use crate::convert::ConvertError;

/// WGS84 semi-major axis [m] and flattening.
const A: f64 = 6_378_137.0;
const F: f64 = 1.0 / 298.257_223_563;
/// UTM scale on the central meridian, false easting [m], false northing south [m].
const K0: f64 = 0.9996;
const FALSE_EASTING: f64 = 500_000.0;
const FALSE_NORTHING_SOUTH: f64 = 10_000_000.0;

/// A point in WGS84 [deg].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geodetic {
    pub lat: f64,
    pub lon: f64,
}

/// How the site's x/y [m] lie on the earth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SiteFrame {
    /// UTM `zone` (north or south), minus an origin: the map's `georeference` (EPSG 326zz /
    /// 327zz, or 258zz, ETRS89, taken as WGS84: the two differ by under a metre, the same
    /// everywhere at one site).
    Utm { epsg: u32, zone: u8, south: bool, origin_east: f64, origin_north: f64 },
    /// A tangent plane at `reference`, x turned `orientation` [rad] counter-clockwise from east.
    Tangent { reference: Geodetic, orientation: f64 },
}

fn bad(field: &'static str, value: f64, min: f64, max: f64, unit: &'static str) -> ConvertError {
    ConvertError::OutOfRange { field, value, min, max, unit }
}

impl SiteFrame {
    /// The frame of a map's georeference: a UTM EPSG code (WGS84 326zz/327zz, ETRS89 258zz).
    pub fn from_epsg(epsg: u32, origin_east: f64, origin_north: f64) -> Result<Self, String> {
        let (zone, south) = match epsg {
            32601..=32660 => (epsg - 32600, false),
            32701..=32760 => (epsg - 32700, true),
            25828..=25838 => (epsg - 25800, false),
            _ => return Err(format!("EPSG {epsg} is not a UTM zone (326zz, 327zz or 258zz)")),
        };
        Ok(SiteFrame::Utm { epsg, zone: zone as u8, south, origin_east, origin_north })
    }

    /// A site's frame: a tangent plane at `reference` (latitude, longitude [deg], orientation
    /// [deg] of x counter-clockwise from east) where one is given, else the map's georeference.
    pub fn of_site(
        georeference: Option<&cimkit_core::map::spec::Georeference>,
        reference: Option<(f64, f64, f64)>,
    ) -> Result<Self, String> {
        match (reference, georeference) {
            (Some((lat, lon, orientation)), _) => Self::tangent(lat, lon, orientation).map_err(|e| e.to_string()),
            (None, Some(g)) => Self::from_epsg(g.epsg, g.origin_east, g.origin_north),
            (None, None) => Err("the map has no georeference: give the site's reference position \
                (latitude, longitude, orientation)"
                .into()),
        }
    }

    /// A tangent frame at `lat`, `lon` [deg], x turned `orientation_deg` counter-clockwise from east.
    pub fn tangent(lat: f64, lon: f64, orientation_deg: f64) -> Result<Self, ConvertError> {
        check(Geodetic { lat, lon })?;
        if !orientation_deg.is_finite() {
            return Err(ConvertError::NonFinite { field: "orientation", value: orientation_deg });
        }
        Ok(SiteFrame::Tangent { reference: Geodetic { lat, lon }, orientation: orientation_deg.to_radians() })
    }

    /// The site point [m] of a WGS84 position.
    pub fn to_site(&self, g: Geodetic) -> Result<(f64, f64), ConvertError> {
        check(g)?;
        Ok(match *self {
            SiteFrame::Utm { zone, south, origin_east, origin_north, .. } => {
                let (e, n) = utm_forward(g, zone, south);
                (e - origin_east, n - origin_north)
            }
            SiteFrame::Tangent { reference, orientation } => {
                let (e, n) = enu(reference, g);
                let (c, s) = (orientation.cos(), orientation.sin());
                (c * e + s * n, -s * e + c * n)
            }
        })
    }

    /// The WGS84 position of a site point [m].
    pub fn to_geodetic(&self, x: f64, y: f64) -> Result<Geodetic, ConvertError> {
        for (field, v) in [("x", x), ("y", y)] {
            if !v.is_finite() {
                return Err(ConvertError::NonFinite { field, value: v });
            }
        }
        let g = match *self {
            SiteFrame::Utm { zone, south, origin_east, origin_north, .. } => {
                utm_inverse(x + origin_east, y + origin_north, zone, south)
            }
            SiteFrame::Tangent { reference, orientation } => {
                let (c, s) = (orientation.cos(), orientation.sin());
                from_enu(reference, c * x - s * y, s * x + c * y)
            }
        };
        check(g)?;
        Ok(g)
    }

    /// At a site point: the angle [rad] from the site's x axis to true east (counter-clockwise)
    /// and the site metres per true metre. An east/north offset or heading there turns by it.
    pub fn east_at(&self, x: f64, y: f64) -> Result<(f64, f64), ConvertError> {
        let g = self.to_geodetic(x, y)?;
        let step = 10.0; // [m]: the map is linear to far below a millimetre over it
        let east = from_enu(g, step, 0.0);
        let (xe, ye) = self.to_site(east)?;
        let (dx, dy) = (xe - x, ye - y);
        Ok((dy.atan2(dx), dx.hypot(dy) / step))
    }
}

fn check(g: Geodetic) -> Result<(), ConvertError> {
    if !g.lat.is_finite() || !(-90.0..=90.0).contains(&g.lat) {
        return Err(bad("latitude", g.lat, -90.0, 90.0, "deg"));
    }
    if !g.lon.is_finite() || !(-180.0..=180.0).contains(&g.lon) {
        return Err(bad("longitude", g.lon, -180.0, 180.0, "deg"));
    }
    Ok(())
}

/// Earth-centred, earth-fixed coordinates [m] of a point on the ellipsoid.
fn ecef(g: Geodetic) -> [f64; 3] {
    let e2 = F * (2.0 - F);
    let (phi, lam) = (g.lat.to_radians(), g.lon.to_radians());
    let n = A / (1.0 - e2 * phi.sin().powi(2)).sqrt();
    [n * phi.cos() * lam.cos(), n * phi.cos() * lam.sin(), n * (1.0 - e2) * phi.sin()]
}

/// The east/north offset [m] of `g` in the tangent plane at `at`.
fn enu(at: Geodetic, g: Geodetic) -> (f64, f64) {
    let (p0, p) = (ecef(at), ecef(g));
    let d = [p[0] - p0[0], p[1] - p0[1], p[2] - p0[2]];
    let (phi, lam) = (at.lat.to_radians(), at.lon.to_radians());
    let east = -lam.sin() * d[0] + lam.cos() * d[1];
    let north = -phi.sin() * lam.cos() * d[0] - phi.sin() * lam.sin() * d[1] + phi.cos() * d[2];
    (east, north)
}

/// The point (on the ellipsoid) east/north [m] of `at` in its tangent plane.
fn from_enu(at: Geodetic, east: f64, north: f64) -> Geodetic {
    let p0 = ecef(at);
    let (phi, lam) = (at.lat.to_radians(), at.lon.to_radians());
    let x = p0[0] - lam.sin() * east - phi.sin() * lam.cos() * north;
    let y = p0[1] + lam.cos() * east - phi.sin() * lam.sin() * north;
    let z = p0[2] + phi.cos() * north;
    // Back to latitude and longitude (Bowring's iteration; the height it drops is the plane's
    // rise above the ellipsoid, centimetres a kilometre out).
    let e2 = F * (2.0 - F);
    let p = x.hypot(y);
    let mut lat = z.atan2(p * (1.0 - e2));
    for _ in 0..5 {
        let n = A / (1.0 - e2 * lat.sin().powi(2)).sqrt();
        let h = p / lat.cos() - n;
        lat = z.atan2(p * (1.0 - e2 * n / (n + h)));
    }
    Geodetic { lat: lat.to_degrees(), lon: y.atan2(x).to_degrees() }
}

/// Krüger's series to n^4 (Karney 2011): millimetres within a UTM zone and well beyond.
struct Series {
    a_big: f64,
    alpha: [f64; 4],
    beta: [f64; 4],
    delta: [f64; 4],
}

fn series() -> Series {
    let n = F / (2.0 - F);
    let (n2, n3, n4) = (n * n, n * n * n, n * n * n * n);
    Series {
        a_big: A / (1.0 + n) * (1.0 + n2 / 4.0 + n4 / 64.0),
        alpha: [
            n / 2.0 - 2.0 * n2 / 3.0 + 5.0 * n3 / 16.0 + 41.0 * n4 / 180.0,
            13.0 * n2 / 48.0 - 3.0 * n3 / 5.0 + 557.0 * n4 / 1440.0,
            61.0 * n3 / 240.0 - 103.0 * n4 / 140.0,
            49561.0 * n4 / 161_280.0,
        ],
        beta: [
            n / 2.0 - 2.0 * n2 / 3.0 + 37.0 * n3 / 96.0 - n4 / 360.0,
            n2 / 48.0 + n3 / 15.0 - 437.0 * n4 / 1440.0,
            17.0 * n3 / 480.0 - 37.0 * n4 / 840.0,
            4397.0 * n4 / 161_280.0,
        ],
        delta: [
            2.0 * n - 2.0 * n2 / 3.0 - 2.0 * n3 + 116.0 * n4 / 45.0,
            7.0 * n2 / 3.0 - 8.0 * n3 / 5.0 - 227.0 * n4 / 45.0,
            56.0 * n3 / 15.0 - 136.0 * n4 / 35.0,
            4279.0 * n4 / 630.0,
        ],
    }
}

fn central_meridian(zone: u8) -> f64 {
    (f64::from(zone) * 6.0 - 183.0).to_radians()
}

fn utm_forward(g: Geodetic, zone: u8, south: bool) -> (f64, f64) {
    let s = series();
    let n = F / (2.0 - F);
    let (phi, lam) = (g.lat.to_radians(), g.lon.to_radians() - central_meridian(zone));
    let k = 2.0 * n.sqrt() / (1.0 + n);
    let t = (phi.sin().atanh() - k * (k * phi.sin()).atanh()).sinh();
    let xi = t.atan2(lam.cos());
    let eta = (lam.sin() / (1.0 + t * t).sqrt()).atanh();
    let (mut e, mut nn) = (eta, xi);
    for (j, a) in s.alpha.iter().enumerate() {
        let m = 2.0 * (j + 1) as f64;
        e += a * (m * xi).cos() * (m * eta).sinh();
        nn += a * (m * xi).sin() * (m * eta).cosh();
    }
    let north0 = if south { FALSE_NORTHING_SOUTH } else { 0.0 };
    (FALSE_EASTING + K0 * s.a_big * e, north0 + K0 * s.a_big * nn)
}

fn utm_inverse(east: f64, north: f64, zone: u8, south: bool) -> Geodetic {
    let s = series();
    let north0 = if south { FALSE_NORTHING_SOUTH } else { 0.0 };
    let xi = (north - north0) / (K0 * s.a_big);
    let eta = (east - FALSE_EASTING) / (K0 * s.a_big);
    let (mut xi1, mut eta1) = (xi, eta);
    for (j, b) in s.beta.iter().enumerate() {
        let m = 2.0 * (j + 1) as f64;
        xi1 -= b * (m * xi).sin() * (m * eta).cosh();
        eta1 -= b * (m * xi).cos() * (m * eta).sinh();
    }
    let chi = (xi1.sin() / eta1.cosh()).asin();
    let mut phi = chi;
    for (j, d) in s.delta.iter().enumerate() {
        phi += d * (2.0 * (j + 1) as f64 * chi).sin();
    }
    let lam = central_meridian(zone) + eta1.sinh().atan2(xi1.cos());
    Geodetic { lat: phi.to_degrees(), lon: lam.to_degrees() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utm_keeps_the_central_meridian_and_the_scale_there() {
        // The central meridian of zone 32 (9 E) at the equator is 500 000 E, 0 N; along it the
        // grid's scale is K0 and its north true north.
        let (e, n) = utm_forward(Geodetic { lat: 0.0, lon: 9.0 }, 32, false);
        assert!((e - FALSE_EASTING).abs() < 1e-6 && n.abs() < 1e-6, "{e} {n}");
        let (e, n) = utm_forward(Geodetic { lat: 48.4, lon: 9.0 }, 32, false);
        let frame = SiteFrame::Utm { epsg: 32632, zone: 32, south: false, origin_east: e, origin_north: n };
        let (angle, scale) = frame.east_at(0.0, 0.0).unwrap();
        assert!(angle.abs() < 1e-6 && (scale - K0).abs() < 1e-6, "{angle} {scale}");
    }

    #[test]
    fn both_frames_round_trip_to_millimetres() {
        let utm = SiteFrame::from_epsg(25832, 571_652.0, 5_364_808.0).unwrap();
        let tangent = SiteFrame::tangent(48.42, 9.97, 30.0).unwrap();
        for frame in [utm, tangent] {
            for (x, y) in [(0.0, 0.0), (250.0, -130.0), (-1200.0, 900.0)] {
                let g = frame.to_geodetic(x, y).unwrap();
                let (x2, y2) = frame.to_site(g).unwrap();
                assert!((x2 - x).abs() < 1e-3 && (y2 - y).abs() < 1e-3, "{frame:?} {x} {y}: {x2} {y2}");
            }
        }
    }

    #[test]
    fn east_is_turned_by_the_frames_orientation_and_the_convergence() {
        let tangent = SiteFrame::tangent(48.42, 9.97, 30.0).unwrap();
        let (angle, scale) = tangent.east_at(0.0, 0.0).unwrap();
        assert!((angle + 30f64.to_radians()).abs() < 1e-6 && (scale - 1.0).abs() < 1e-6);
        // East of the central meridian true north leans west of grid north by the convergence,
        // about (lon - lon0) sin(lat) to first order: 0.71 deg at Ulm-Lehr (9.95 E, 48.42 N).
        let utm = SiteFrame::from_epsg(32632, 571_652.0, 5_364_808.0).unwrap();
        let g = utm.to_geodetic(0.0, 0.0).unwrap();
        let first_order = (g.lon - 9.0) * g.lat.to_radians().sin();
        let (angle, scale) = utm.east_at(0.0, 0.0).unwrap();
        assert!((angle.to_degrees() - first_order).abs() < 0.01, "{} {first_order}", angle.to_degrees());
        assert!((scale - 0.9996).abs() < 1e-4, "{scale}");
    }
}
