//! The track map: the curvature of the line along its length, as a train
//! with a track database knows it, looked up at the odometer's position.
//!
//! It is design data given to the controller at start-up (built from the
//! line's geometry), never the simulator's state: what the controller knows
//! of where it is comes from the odometer in the sensor frame, with that
//! odometer's errors.

/// One piece of the line: curvature linear in position from `start_m` to
/// `start_m + length_m` (constant on straight track and in circular
/// curves, a ramp in a clothoid transition).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapPiece {
    /// Where the piece starts along the line.
    pub start_m: f64,
    /// Its length.
    pub length_m: f64,
    /// Curvature at its start, positive in a right-hand curve.
    pub curvature_start_1pm: f64,
    /// Curvature at its end.
    pub curvature_end_1pm: f64,
}

/// The line's curvature by position. Off the map (before its start or past
/// its end) the line is taken as straight.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TrackMap {
    pieces: Vec<MapPiece>,
}

impl TrackMap {
    /// A map of `pieces`, which must follow each other along the line.
    pub fn new(pieces: Vec<MapPiece>) -> Self {
        for w in pieces.windows(2) {
            assert!(
                (w[0].start_m + w[0].length_m - w[1].start_m).abs() < 1e-6,
                "map pieces must follow each other: {w:?}"
            );
        }
        assert!(pieces.iter().all(|p| p.length_m > 0.0));
        Self { pieces }
    }

    /// Whether the map has any piece.
    pub fn is_empty(&self) -> bool {
        self.pieces.is_empty()
    }

    /// The curvature at position `s_m` (a binary search: no allocation).
    pub fn curvature_at(&self, s_m: f64) -> f64 {
        if !s_m.is_finite() {
            return 0.0;
        }
        let i = self
            .pieces
            .partition_point(|p| p.start_m + p.length_m <= s_m);
        match self.pieces.get(i) {
            Some(p) if s_m >= p.start_m => {
                let x = (s_m - p.start_m) / p.length_m;
                p.curvature_start_1pm + (p.curvature_end_1pm - p.curvature_start_1pm) * x
            }
            _ => 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn baseline() -> TrackMap {
        let k = 1.0 / 300.0;
        TrackMap::new(vec![
            MapPiece {
                start_m: 0.0,
                length_m: 60.0,
                curvature_start_1pm: 0.0,
                curvature_end_1pm: 0.0,
            },
            MapPiece {
                start_m: 60.0,
                length_m: 85.0,
                curvature_start_1pm: 0.0,
                curvature_end_1pm: k,
            },
            MapPiece {
                start_m: 145.0,
                length_m: 750.0,
                curvature_start_1pm: k,
                curvature_end_1pm: k,
            },
        ])
    }

    #[test]
    fn curvature_follows_the_pieces_and_is_straight_off_the_map() {
        let m = baseline();
        let k = 1.0 / 300.0;
        assert_eq!(m.curvature_at(-5.0), 0.0);
        assert_eq!(m.curvature_at(30.0), 0.0);
        assert!((m.curvature_at(60.0 + 42.5) - 0.5 * k).abs() < 1e-15);
        assert_eq!(m.curvature_at(145.0), k);
        assert_eq!(m.curvature_at(500.0), k);
        assert_eq!(m.curvature_at(2000.0), 0.0);
        assert_eq!(m.curvature_at(f64::NAN), 0.0);
        assert_eq!(TrackMap::default().curvature_at(100.0), 0.0);
    }
}
