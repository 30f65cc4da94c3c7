//! Track geometry: a sequence of straight, transition (clothoid with a linear
//! cant ramp) and circular segments along the centre line.
//!
//! Curvature and cant are piecewise linear in the track position `s`, so the
//! heading integral `K1(s) = ∫κ` and its integral `K2(s) = ∫K1` are piecewise
//! polynomials computed exactly. From them come the two geometry terms every
//! suspension between two bodies needs: the lateral offset of the centre line
//! at `s + d` from the tangent at `s`, and the relative heading.
//!
//! Sign convention: curvature is positive in a right-hand (clockwise) curve,
//! whose centre lies on the -y (right) side; cant is positive with the left
//! rail high. The track is straight and level before its first segment and
//! after its last.

use crate::irregularity::{Irregularity, IrregularitySpec, RailPoint};
use rt_core::param::{check_range, ParamError};
use serde::{Deserialize, Serialize};

/// Which way a curve turns, seen in the running direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Direction {
    /// Clockwise: the left rail is the outer rail (the paper's curve).
    Right,
    /// Counter-clockwise: the right rail is the outer rail.
    Left,
}

/// One segment as the user writes it in the config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum SegmentSpec {
    /// Straight, level track.
    Straight {
        /// Length along the centre line.
        #[serde(rename = "length-m")]
        length_m: f64,
    },
    /// A clothoid: curvature and cant change linearly from the end of the
    /// previous segment to the start of the next one.
    Transition {
        /// Length along the centre line.
        #[serde(rename = "length-m")]
        length_m: f64,
    },
    /// A circular curve with constant cant.
    Curve {
        /// Length along the centre line.
        #[serde(rename = "length-m")]
        length_m: f64,
        /// Radius of the centre line.
        #[serde(rename = "radius-m")]
        radius_m: f64,
        /// Cant (superelevation of the outer rail).
        #[serde(rename = "cant-mm")]
        cant_mm: f64,
        /// Which way the curve turns.
        direction: Direction,
    },
}

impl SegmentSpec {
    /// Length along the centre line.
    pub fn length_m(&self) -> f64 {
        match self {
            SegmentSpec::Straight { length_m }
            | SegmentSpec::Transition { length_m }
            | SegmentSpec::Curve { length_m, .. } => *length_m,
        }
    }

    /// (curvature, cant) of the segment if it is not a transition.
    fn fixed(&self) -> Option<(f64, f64)> {
        match self {
            SegmentSpec::Straight { .. } => Some((0.0, 0.0)),
            SegmentSpec::Transition { .. } => None,
            SegmentSpec::Curve {
                radius_m,
                cant_mm,
                direction,
                ..
            } => {
                let sign = match direction {
                    Direction::Right => 1.0,
                    Direction::Left => -1.0,
                };
                Some((sign / radius_m, sign * cant_mm * 1e-3))
            }
        }
    }
}

/// The paper's run (baseline notes): straight, transition, 750 m of R = 300 m
/// with 152 mm cant, transition, straight. At 75 km/h the car body is in the
/// circular curve from about 7 s to 43 s when it starts at s = 0.
pub fn baseline_segments() -> Vec<SegmentSpec> {
    vec![
        SegmentSpec::Straight { length_m: 60.0 },
        SegmentSpec::Transition { length_m: 85.0 },
        SegmentSpec::Curve {
            length_m: 750.0,
            radius_m: 300.0,
            cant_mm: 152.0,
            direction: Direction::Right,
        },
        SegmentSpec::Transition { length_m: 85.0 },
        SegmentSpec::Straight { length_m: 150.0 },
    ]
}

/// Geometry of the track at one position.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TrackPoint {
    /// Track position.
    pub s_m: f64,
    /// Curvature, positive in a right-hand curve.
    pub curvature_1pm: f64,
    /// d(curvature)/ds.
    pub curvature_slope_1pm2: f64,
    /// Cant (height of the left rail over the right one).
    pub cant_m: f64,
    /// K1(s): the integral of curvature from the start (heading turned, rad).
    pub k1: f64,
    /// K2(s): the integral of K1.
    pub k2: f64,
    /// Where the actual rails lie off the design geometry (all zero on
    /// smooth track): what the wheels and the lasers see, not what the
    /// suspension's geometry terms use.
    pub rail: RailPoint,
}

#[derive(Debug, Clone, Copy)]
struct Segment {
    s0: f64,
    length: f64,
    kappa0: f64,
    kappa1: f64,
    cant0: f64,
    k1_0: f64,
    k2_0: f64,
    /// d(curvature)/ds and d(cant)/ds, worked out once here rather than at
    /// every lookup (the same division, so the same numbers).
    slope: f64,
    cant_slope: f64,
}

/// The track: resolved segments with their integrals.
#[derive(Debug, Clone)]
pub struct Track {
    segments: Vec<Segment>,
    end: TrackPoint,
    irregularity: Option<Irregularity>,
}

/// Why a list of segments does not make a track.
#[derive(Debug, Clone, PartialEq)]
pub enum TrackError {
    /// A field out of range.
    Param(ParamError),
    /// Two transitions in a row, or a transition with nothing to join.
    Transition {
        /// Index of the segment (from 0).
        index: usize,
        /// What is wrong.
        why: &'static str,
    },
}

impl std::fmt::Display for TrackError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TrackError::Param(e) => write!(f, "{e}"),
            TrackError::Transition { index, why } => {
                write!(f, "`track.segment[{index}]`: {why}")
            }
        }
    }
}

impl std::error::Error for TrackError {}

impl From<ParamError> for TrackError {
    fn from(e: ParamError) -> Self {
        TrackError::Param(e)
    }
}

impl Track {
    /// Resolves the segments: each transition joins the end of the segment
    /// before it to the start of the one after it (straight and level at the
    /// two ends of the track).
    pub fn new(specs: &[SegmentSpec]) -> Result<Self, TrackError> {
        let mut segments = Vec::with_capacity(specs.len());
        let (mut s, mut k1, mut k2) = (0.0, 0.0, 0.0);
        for (i, spec) in specs.iter().enumerate() {
            let key = |f: &str| format!("track.segment[{i}].{f}");
            check_range(&key("length-m"), spec.length_m(), 0.1, 1e6)?;
            if let SegmentSpec::Curve {
                radius_m, cant_mm, ..
            } = spec
            {
                check_range(&key("radius-m"), *radius_m, 10.0, 1e6)?;
                check_range(&key("cant-mm"), *cant_mm, 0.0, 200.0)?;
            }
            let (kappa0, cant0, kappa1, cant1) = match spec.fixed() {
                Some((k, c)) => (k, c, k, c),
                None => {
                    let before = if i == 0 {
                        Some((0.0, 0.0))
                    } else {
                        specs[i - 1].fixed()
                    };
                    let after = specs.get(i + 1).map_or(Some((0.0, 0.0)), |n| n.fixed());
                    match (before, after) {
                        (Some(b), Some(a)) => (b.0, b.1, a.0, a.1),
                        _ => {
                            return Err(TrackError::Transition {
                                index: i,
                                why: "a transition must sit between two segments that are not transitions",
                            })
                        }
                    }
                }
            };
            let length = spec.length_m();
            let seg = Segment {
                s0: s,
                length,
                kappa0,
                kappa1,
                cant0,
                k1_0: k1,
                k2_0: k2,
                slope: (kappa1 - kappa0) / length,
                cant_slope: (cant1 - cant0) / length,
            };
            let end = seg.at(s + seg.length);
            k1 = end.k1;
            k2 = end.k2;
            s += seg.length;
            segments.push(seg);
        }
        let end = TrackPoint {
            s_m: s,
            curvature_1pm: 0.0,
            curvature_slope_1pm2: 0.0,
            cant_m: 0.0,
            k1,
            k2,
            rail: RailPoint::default(),
        };
        Ok(Self {
            segments,
            end,
            irregularity: None,
        })
    }

    /// The same track with irregular rails drawn from `spec` over its whole
    /// length (nothing changes when the spec is not enabled).
    pub fn with_irregularities(self, spec: &IrregularitySpec) -> Result<Self, TrackError> {
        spec.validate("track.irregularities")?;
        let irregularity = spec
            .enabled
            .then(|| Irregularity::generate(spec, 0.0, self.end.s_m));
        Ok(Self {
            irregularity,
            ..self
        })
    }

    /// The irregular rails, if the track has them.
    pub fn irregularity(&self) -> Option<&Irregularity> {
        self.irregularity.as_ref()
    }

    /// The curvature of each segment as (start, length, curvature at its
    /// start, at its end): linear in between, what a track map holds.
    pub fn curvature_pieces(&self) -> impl Iterator<Item = (f64, f64, f64, f64)> + '_ {
        self.segments
            .iter()
            .map(|s| (s.s0, s.length, s.kappa0, s.kappa1))
    }

    /// Total length of the segments.
    pub fn length_m(&self) -> f64 {
        self.end.s_m
    }

    /// The largest curvature magnitude on the track, with its sign.
    pub fn dominant_curvature_1pm(&self) -> f64 {
        self.segments
            .iter()
            .flat_map(|s| [s.kappa0, s.kappa1])
            .fold(0.0, |acc: f64, k| if k.abs() > acc.abs() { k } else { acc })
    }

    /// The geometry at track position `s` (any real number).
    pub fn at(&self, s: f64) -> TrackPoint {
        let mut p = self.design_at(s);
        if let Some(irr) = &self.irregularity {
            p.rail = irr.at(s);
        }
        p
    }

    /// The design geometry at `s`, without the rails' irregularity (what
    /// the suspensions between bodies span).
    pub fn design_at(&self, s: f64) -> TrackPoint {
        if s <= 0.0 {
            return TrackPoint {
                s_m: s,
                ..TrackPoint::default()
            };
        }
        if s >= self.end.s_m {
            let mut p = self.end;
            p.k2 += p.k1 * (s - self.end.s_m);
            p.s_m = s;
            return p;
        }
        // Few segments: a linear search is both simple and fast.
        let seg = self
            .segments
            .iter()
            .rev()
            .find(|seg| s >= seg.s0)
            .expect("s > 0 lies in some segment");
        seg.at(s)
    }

    /// Lateral offset of the centre line at `b.s` from the tangent at `a.s`,
    /// in the frame of `a` (positive to the left):
    /// `Δ = -(K2(b) - K2(a) - (s_b - s_a) K1(a))`. For a constant curvature κ
    /// it is `-κ d²/2`.
    pub fn offset_between(a: &TrackPoint, b: &TrackPoint) -> f64 {
        -(b.k2 - a.k2 - (b.s_m - a.s_m) * a.k1)
    }

    /// Heading of the centre line at `b` relative to that at `a`
    /// (counter-clockwise positive): `-(K1(b) - K1(a))`.
    pub fn heading_between(a: &TrackPoint, b: &TrackPoint) -> f64 {
        -(b.k1 - a.k1)
    }

    /// d/ds of [`Track::offset_between`] when both points move together
    /// (the distance `d` between them fixed): `d κ(a) + heading_between`.
    pub fn offset_between_rate(a: &TrackPoint, b: &TrackPoint) -> f64 {
        (b.s_m - a.s_m) * a.curvature_1pm + Self::heading_between(a, b)
    }
}

impl Segment {
    fn at(&self, s: f64) -> TrackPoint {
        let u = s - self.s0;
        let (slope, cant_slope) = (self.slope, self.cant_slope);
        TrackPoint {
            s_m: s,
            curvature_1pm: self.kappa0 + slope * u,
            curvature_slope_1pm2: slope,
            cant_m: self.cant0 + cant_slope * u,
            k1: self.k1_0 + self.kappa0 * u + slope * u * u / 2.0,
            k2: self.k2_0 + self.k1_0 * u + self.kappa0 * u * u / 2.0 + slope * u * u * u / 6.0,
            rail: RailPoint::default(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn baseline() -> Track {
        Track::new(&baseline_segments()).unwrap()
    }

    #[test]
    fn curvature_and_cant_follow_the_segments() {
        let t = baseline();
        assert_eq!(t.length_m(), 1130.0);
        assert_eq!(t.at(30.0).curvature_1pm, 0.0);
        // Half-way along the first transition: half the curvature and cant.
        let p = t.at(60.0 + 42.5);
        assert!((p.curvature_1pm - 0.5 / 300.0).abs() < 1e-15);
        assert!((p.cant_m - 0.076).abs() < 1e-15);
        assert!((p.curvature_slope_1pm2 - 1.0 / (300.0 * 85.0)).abs() < 1e-15);
        let p = t.at(500.0);
        assert!((p.curvature_1pm - 1.0 / 300.0).abs() < 1e-15);
        assert_eq!(p.curvature_slope_1pm2, 0.0);
        assert!((p.cant_m - 0.152).abs() < 1e-15);
        assert_eq!(t.dominant_curvature_1pm(), 1.0 / 300.0);
    }

    #[test]
    fn heading_integral_is_the_turned_angle() {
        // Independent: the curve turns 750/300 rad, each transition half its
        // length times the full curvature.
        let t = baseline();
        let turned = 750.0 / 300.0 + 2.0 * 0.5 * 85.0 / 300.0;
        assert!((t.at(2000.0).k1 - turned).abs() < 1e-12);
    }

    #[test]
    fn offset_in_a_circular_curve_is_the_versine() {
        // In a circle of radius R, a point d ahead lies R(1 - cos(d/R)) off
        // the tangent, towards the centre (the -y side of a right curve).
        // The small-angle form -d²/2R, which the linear model uses, is exact
        // to O(d⁴/R³): 7 µm at d = 6.9 m, R = 300 m.
        let t = baseline();
        for d in [-6.9, -1.05, 1.05, 6.9] {
            let a = t.at(500.0);
            let b = t.at(500.0 + d);
            let versine = -300.0 * (1.0 - (d / 300.0_f64).cos());
            let off = Track::offset_between(&a, &b);
            assert!((off + d * d / 600.0).abs() < 1e-12, "d = {d}");
            assert!((off - versine).abs() < 1e-5, "d = {d}");
            assert!((Track::heading_between(&a, &b) + d / 300.0).abs() < 1e-12);
            // Moving both points together in a circle changes nothing.
            assert!(Track::offset_between_rate(&a, &b).abs() < 1e-12);
        }
    }

    #[test]
    fn offset_rate_matches_a_finite_difference_in_a_transition() {
        let t = baseline();
        let d = 6.9;
        let f = |s: f64| Track::offset_between(&t.at(s), &t.at(s + d));
        let s = 80.0;
        let fd = (f(s + 1e-3) - f(s - 1e-3)) / 2e-3;
        let an = Track::offset_between_rate(&t.at(s), &t.at(s + d));
        assert!((fd - an).abs() < 1e-9, "{fd} {an}");
    }

    #[test]
    fn a_transition_needs_fixed_neighbours() {
        let e = Track::new(&[
            SegmentSpec::Transition { length_m: 10.0 },
            SegmentSpec::Transition { length_m: 10.0 },
        ])
        .unwrap_err();
        assert!(e.to_string().contains("track.segment[0]"), "{e}");
        let e = Track::new(&[SegmentSpec::Curve {
            length_m: 10.0,
            radius_m: 1.0,
            cant_mm: 0.0,
            direction: Direction::Left,
        }])
        .unwrap_err();
        assert!(e.to_string().contains("track.segment[0].radius-m"), "{e}");
    }

    #[test]
    fn segments_parse_from_toml_and_refuse_unknown_keys() {
        #[derive(Deserialize)]
        struct T {
            segment: Vec<SegmentSpec>,
        }
        let ok: T = toml::from_str(
            "[[segment]]\nkind = \"curve\"\nlength-m = 10\nradius-m = 300\ncant-mm = 10\ndirection = \"left\"\n",
        )
        .unwrap();
        assert_eq!(ok.segment.len(), 1);
        assert!(toml::from_str::<T>(
            "[[segment]]\nkind = \"straight\"\nlength-m = 10\nradius = 3\n"
        )
        .is_err());
    }
}
