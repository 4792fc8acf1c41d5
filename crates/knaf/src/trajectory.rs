//! The bounded trajectory of a test drive: every visited position while there are few, a
//! decimated one (the stride doubling each time the buffer fills) when there are many, so
//! memory does not grow with the number of steps.

/// At most this many positions are kept in [`crate::TestResult::trajectory`] (about 5 MB while
/// recording). A drive of fewer positions keeps all of them.
pub const TRAJECTORY_POINTS: usize = 100_000;

/// At most this many crashes are marked in [`crate::TestResult::crash_indices`]; past it every
/// second marked crash is dropped (the line still breaks there), and so on.
pub const CRASH_MARKS: usize = 10_000;

#[derive(Clone, Copy, Debug)]
struct Kept {
    xy: (f64, f64),
    /// Position number in the whole drive, from 0.
    seq: u64,
    /// The crash number (from 0) if this position is a marked crash.
    crash: Option<u64>,
    /// The line is broken between this position and the next kept one.
    pen_up: bool,
}

/// What [`Recorder::finish`] returns: positions, marked crashes and line breaks, as indices
/// into the positions.
pub(crate) struct Recorded {
    pub trajectory: Vec<(f64, f64)>,
    pub crash_indices: Vec<usize>,
    pub breaks: Vec<usize>,
}

/// Records a drive in bounded memory.
///
/// Invariants: kept positions are in drive order; position 0 and every marked crash are kept;
/// a normal position is kept only if its number is a multiple of `stride`; at most
/// `point_cap` positions and `crash_cap` marks; the line between two consecutive kept
/// positions is unbroken only if the drive had no crash or reset between them.
#[derive(Debug)]
pub(crate) struct Recorder {
    kept: Vec<Kept>,
    stride: u64,
    crash_stride: u64,
    marked: usize,
    seen: u64,
    crashes: u64,
    last: Option<Kept>,
    point_cap: usize,
    crash_cap: usize,
}

impl Recorder {
    pub fn new() -> Self {
        Self::with_caps(TRAJECTORY_POINTS, CRASH_MARKS)
    }

    /// `crash_cap` must be below `point_cap` (so compaction always frees room).
    pub fn with_caps(point_cap: usize, crash_cap: usize) -> Self {
        assert!(crash_cap >= 1 && point_cap > 2 * crash_cap + 2, "bad caps");
        Self {
            kept: Vec::with_capacity(point_cap + 1),
            stride: 1,
            crash_stride: 1,
            marked: 0,
            seen: 0,
            crashes: 0,
            last: None,
            point_cap,
            crash_cap,
        }
    }

    /// The next position of the drive.
    pub fn push(&mut self, xy: (f64, f64)) {
        let p = Kept {
            xy,
            seq: self.seen,
            crash: None,
            pen_up: false,
        };
        self.seen += 1;
        self.last = Some(p);
        if p.seq.is_multiple_of(self.stride) {
            self.kept.push(p);
            self.compact();
        }
    }

    /// The drive is cut after the last position pushed (a reset follows): marked as a crash
    /// if `crash`, else (a truncation) only a break in the line.
    pub fn cut(&mut self, crash: bool) {
        let Some(last) = self.last else { return };
        let number = crash.then(|| {
            self.crashes += 1;
            self.crashes - 1
        });
        let mark = number.filter(|c| c.is_multiple_of(self.crash_stride));
        let is_kept = self.kept.last().is_some_and(|k| k.seq == last.seq);
        if mark.is_some() && !is_kept {
            self.kept.push(last);
        }
        if let Some(k) = self.kept.last_mut() {
            // Either `last` itself or the kept position before it: the line from there on
            // would cross the reset.
            k.pen_up = true;
            if mark.is_some() {
                k.crash = mark;
                self.marked += 1;
            }
        }
        if self.marked > self.crash_cap {
            self.crash_stride *= 2;
            let stride = self.crash_stride;
            for k in &mut self.kept {
                if k.crash.is_some_and(|c| !c.is_multiple_of(stride)) {
                    k.crash = None;
                }
            }
            self.marked = self.kept.iter().filter(|k| k.crash.is_some()).count();
        }
        self.compact();
    }

    /// Doubles the stride until the kept positions fit, moving each dropped position's break
    /// to the kept position before it.
    fn compact(&mut self) {
        while self.kept.len() > self.point_cap {
            self.stride *= 2;
            let stride = self.stride;
            let mut out = 0;
            for i in 0..self.kept.len() {
                let k = self.kept[i];
                if k.seq.is_multiple_of(stride) || k.crash.is_some() {
                    self.kept[out] = k;
                    out += 1;
                } else if k.pen_up {
                    // Position 0 is always kept, so there is a kept position before.
                    self.kept[out - 1].pen_up = true;
                }
            }
            self.kept.truncate(out);
        }
    }

    /// The recorded drive; the last position is always included.
    pub fn finish(mut self) -> Recorded {
        if let Some(last) = self.last
            && self.kept.last().is_none_or(|k| k.seq != last.seq)
        {
            // One past the cap at most.
            self.kept.push(last);
        }
        let mut r = Recorded {
            trajectory: Vec::with_capacity(self.kept.len()),
            crash_indices: Vec::new(),
            breaks: Vec::new(),
        };
        for (i, k) in self.kept.iter().enumerate() {
            r.trajectory.push(k.xy);
            if k.crash.is_some() {
                r.crash_indices.push(i);
            }
            if k.pen_up {
                r.breaks.push(i);
            }
        }
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A drive: positions 0..n, with cuts (crash or truncation) after some of them.
    fn record(n: u64, cut_every: u64, caps: (usize, usize)) -> (Recorded, Vec<(u64, bool)>) {
        let mut r = Recorder::with_caps(caps.0, caps.1);
        let mut cuts = Vec::new();
        for i in 0..n {
            r.push((i as f64, 0.0));
            if cut_every > 0 && i % cut_every == cut_every - 1 && i + 1 < n {
                let crash = (i / cut_every) % 3 != 2;
                r.cut(crash);
                cuts.push((i, crash));
            }
        }
        (r.finish(), cuts)
    }

    #[test]
    fn short_drives_are_kept_whole() {
        let (r, cuts) = record(1000, 37, (TRAJECTORY_POINTS, CRASH_MARKS));
        assert_eq!(r.trajectory.len(), 1000);
        let crashes: Vec<usize> = cuts.iter().filter(|c| c.1).map(|c| c.0 as usize).collect();
        let all: Vec<usize> = cuts.iter().map(|c| c.0 as usize).collect();
        assert_eq!(r.crash_indices, crashes);
        assert_eq!(r.breaks, all);
    }

    proptest! {
        #[test]
        fn long_drives_are_bounded_and_faithful(
            n in 1u64..20_000,
            cut_every in 0u64..50,
            cap in 8usize..200,
        ) {
            let caps = (2 * cap + 3 + cap / 2, cap);
            let (r, cuts) = record(n, cut_every, caps);
            // Bounded.
            prop_assert!(r.trajectory.len() <= caps.0 + 1);
            prop_assert!(r.crash_indices.len() <= caps.1);
            // In order, real positions, first and last kept.
            let seqs: Vec<u64> = r.trajectory.iter().map(|p| p.0 as u64).collect();
            prop_assert!(seqs.windows(2).all(|w| w[0] < w[1]));
            prop_assert_eq!(seqs[0], 0);
            prop_assert_eq!(*seqs.last().unwrap(), n - 1);
            // Marked crashes are crashes.
            for &c in &r.crash_indices {
                prop_assert!(cuts.contains(&(seqs[c], true)));
            }
            // A drawn segment never spans a cut.
            for i in 0..seqs.len() - 1 {
                let spans = cuts.iter().any(|c| seqs[i] <= c.0 && c.0 < seqs[i + 1]);
                prop_assert_eq!(spans, r.breaks.contains(&i), "segment {}", i);
            }
            // Every crash is marked while there are few.
            let crashes = cuts.iter().filter(|c| c.1).count();
            if crashes <= caps.1 {
                prop_assert_eq!(r.crash_indices.len(), crashes);
            }
        }
    }
}
