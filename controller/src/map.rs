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
#[derive(Debug, Clone, Default)]
pub struct TrackMap {
    pieces: Vec<MapPiece>,
    /// The piece the last lookup found: the law asks about nearby
    /// positions, a few times per tick, so the next answer is nearly
    /// always this piece or the one after it.
    hint: std::cell::Cell<usize>,
}

impl PartialEq for TrackMap {
    fn eq(&self, other: &Self) -> bool {
        self.pieces == other.pieces
    }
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
        Self {
            pieces,
            hint: std::cell::Cell::new(0),
        }
    }

    /// Where piece `i` ends.
    fn end_m(&self, i: usize) -> f64 {
        let p = &self.pieces[i];
        p.start_m + p.length_m
    }

    /// The first piece that ends after `s_m` (`pieces.len()` when none
    /// does): the hint or the piece after it when one of them is, else a
    /// binary search.
    fn piece_index(&self, s_m: f64) -> usize {
        let n = self.pieces.len();
        let is_first_ending_after =
            |i: usize| i < n && self.end_m(i) > s_m && (i == 0 || self.end_m(i - 1) <= s_m);
        let h = self.hint.get();
        let i = if is_first_ending_after(h) {
            h
        } else if is_first_ending_after(h + 1) {
            h + 1
        } else {
            self.pieces
                .partition_point(|p| p.start_m + p.length_m <= s_m)
        };
        if i < n {
            self.hint.set(i);
        }
        i
    }

    /// Whether the map has any piece.
    pub fn is_empty(&self) -> bool {
        self.pieces.is_empty()
    }

    /// The curvature at position `s_m` (no allocation).
    pub fn curvature_at(&self, s_m: f64) -> f64 {
        if !s_m.is_finite() {
            return 0.0;
        }
        let i = self.piece_index(s_m);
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

    /// The last piece found speeds the next lookup up and never changes an
    /// answer: lookups in any order (forwards in small steps as the law
    /// makes them, back, across several pieces, off the map, exactly on
    /// the joints) agree bit for bit with a plain binary search.
    #[test]
    fn the_remembered_piece_never_changes_an_answer() {
        let m = baseline();
        // The lookup without any memory: the first piece that ends after s.
        let fresh = |s: f64| {
            let pieces = &baseline().pieces;
            let i = pieces.partition_point(|p| p.start_m + p.length_m <= s);
            match pieces.get(i) {
                Some(p) if s >= p.start_m => {
                    let x = (s - p.start_m) / p.length_m;
                    p.curvature_start_1pm + (p.curvature_end_1pm - p.curvature_start_1pm) * x
                }
                _ => 0.0,
            }
        };
        let mut positions: Vec<f64> = (0..2000).map(|i| -10.0 + 0.5 * i as f64).collect();
        positions.extend([60.0, 145.0, 895.0, 59.999, 145.0001, 10.0, 700.0, 0.0, -1.0]);
        positions.extend([2000.0, 100.0, 60.0, 894.9, 895.0, 30.0, 144.99]);
        positions.extend((0..500).map(|i| 900.0 - 1.7 * i as f64));
        for s in positions {
            assert_eq!(m.curvature_at(s).to_bits(), fresh(s).to_bits(), "at {s} m");
        }
        // Equality is the pieces', whatever each map last looked up.
        assert_eq!(m, baseline());
    }
}
