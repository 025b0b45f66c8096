//! View transfer: the ego view's table-top layout mapped into the robot view, as scene context
//! for one hypothesis.
//!
//! Objects on one surface seen by two cameras are related by a plane homography
//! ([`Homography`], four pairs fix one). Where the scene has too few objects for that, an
//! [`Affine`] map (three pairs) stands in; it ignores the difference in perspective between a
//! grazing first-person view and a camera looking down at the near table, which costs tens of
//! pixels across the table. For a hypothesis (gazed ego object → one robot object), every map
//! through it and a minimal sample of appearance-compatible pairs is tried, and the map under
//! which the most other ego objects land on a robot object that looks like them wins. A table
//! holds few objects, so the minimal samples are enumerated rather than drawn (RANSAC without
//! the randomness). The winner's inliers are refitted by least squares and scored again.
//!
//! Unlike triangle orientations, distances tell apart two look-alikes that sit on the same side
//! of every other object; unlike a fit over all matches, a robot hand held above the table (no
//! planar map explains it) is simply an outlier.

use gaze2act_messages::PixelPoint;

/// A map between the two views' images of the table plane, fitted to object centroid pairs.
pub(crate) trait PlaneMap: Sized {
    /// Pairs (the hypothesis included) that fix a map: a minimal sample.
    const SAMPLE: usize;
    /// What a fit knows of the two views besides the pairs (`()` for maps of pixels alone).
    type Views;
    /// The least-squares map of at least `SAMPLE` pairs; `None` when they are degenerate.
    fn fit(pairs: &[(PixelPoint, PixelPoint)], views: &Self::Views) -> Option<Self>;
    fn apply(&self, p: PixelPoint) -> PixelPoint;
    /// The map's linear part at `p` (row-major), `None` where `p` maps to infinity or behind it.
    fn jacobian(&self, p: PixelPoint) -> Option<[[f32; 2]; 2]>;
    /// Whether the map could be the view change, judged at the ego objects `at` it would move.
    /// Maps of pixels alone must keep within `limits` everywhere.
    fn plausible(&self, limits: &MapLimits, at: &[PixelPoint]) -> bool {
        limits.admits(self, at)
    }
    /// Lengths on the plane, robot per ego, where the map knows the plane (`None`: pixels).
    fn plane_scale(&self) -> Option<f32> {
        None
    }
}

/// A least-squares affine map between two views' points.
#[derive(Debug, Clone)]
pub(crate) struct Affine {
    /// Rows `[a, b, c]`: `x' = a·u + b·v + c`, then `y'`.
    rows: [[f32; 3]; 2],
    /// Centre subtracted before fitting (conditioning).
    centre: (f32, f32),
}

impl PlaneMap for Affine {
    const SAMPLE: usize = 3;
    type Views = ();

    fn fit(pairs: &[(PixelPoint, PixelPoint)], _: &()) -> Option<Self> {
        let n = pairs.len() as f32;
        let centre = (
            pairs.iter().map(|p| p.0.u).sum::<f32>() / n,
            pairs.iter().map(|p| p.0.v).sum::<f32>() / n,
        );
        let mut ata = nalgebra::Matrix3::<f64>::zeros();
        let mut atx = nalgebra::Vector3::<f64>::zeros();
        let mut aty = nalgebra::Vector3::<f64>::zeros();
        for (e, r) in pairs {
            let a =
                nalgebra::Vector3::new(f64::from(e.u - centre.0), f64::from(e.v - centre.1), 1.0);
            ata += a * a.transpose();
            atx += a * f64::from(r.u);
            aty += a * f64::from(r.v);
        }
        let inv = ata.try_inverse()?;
        let (x, y) = (inv * atx, inv * aty);
        let row = |v: nalgebra::Vector3<f64>| [v[0] as f32, v[1] as f32, v[2] as f32];
        Some(Self {
            rows: [row(x), row(y)],
            centre,
        })
    }

    fn apply(&self, p: PixelPoint) -> PixelPoint {
        let (u, v) = (p.u - self.centre.0, p.v - self.centre.1);
        let [a, b] = &self.rows;
        PixelPoint {
            u: a[0] * u + a[1] * v + a[2],
            v: b[0] * u + b[1] * v + b[2],
        }
    }

    fn jacobian(&self, _: PixelPoint) -> Option<[[f32; 2]; 2]> {
        let [a, b] = &self.rows;
        Some([[a[0], a[1]], [b[0], b[1]]])
    }
}

/// A plane-to-plane homography: what two pinhole views of one flat surface are related by.
/// Where the views' perspective differs (a grazing first-person view against a camera looking
/// down at the near table), an affine map is off by tens of pixels across the table.
#[derive(Debug, Clone)]
pub(crate) struct Homography {
    /// Maps ego pixels to robot pixels, both in homogeneous coordinates.
    h: nalgebra::Matrix3<f64>,
}

/// Hartley normalisation: centroid at the origin, mean distance √2.
fn normalising(points: impl Iterator<Item = PixelPoint> + Clone) -> Option<nalgebra::Matrix3<f64>> {
    let n = points.clone().count() as f64;
    let (cu, cv) = points.clone().fold((0.0, 0.0), |(u, v), p| {
        (u + f64::from(p.u) / n, v + f64::from(p.v) / n)
    });
    let spread = points
        .map(|p| ((f64::from(p.u) - cu).powi(2) + (f64::from(p.v) - cv).powi(2)).sqrt())
        .sum::<f64>()
        / n;
    if spread <= 1e-9 {
        return None;
    }
    let s = std::f64::consts::SQRT_2 / spread;
    Some(nalgebra::Matrix3::new(
        s,
        0.0,
        -s * cu,
        0.0,
        s,
        -s * cv,
        0.0,
        0.0,
        1.0,
    ))
}

impl Homography {
    /// The map `h` (ego pixels to robot pixels, homogeneous), its sign such that ego points in
    /// front of both views have positive `w`.
    pub(crate) fn from_matrix(h: nalgebra::Matrix3<f64>) -> Option<Self> {
        h.iter().all(|x| x.is_finite()).then_some(Self { h })
    }
}

impl PlaneMap for Homography {
    const SAMPLE: usize = 4;
    type Views = ();

    fn fit(pairs: &[(PixelPoint, PixelPoint)], _: &()) -> Option<Self> {
        if pairs.len() < Self::SAMPLE {
            return None;
        }
        let te = normalising(pairs.iter().map(|p| p.0))?;
        let tr = normalising(pairs.iter().map(|p| p.1))?;
        let normalised = pairs.iter().map(|(e, r)| {
            let e = te * nalgebra::Vector3::new(f64::from(e.u), f64::from(e.v), 1.0);
            let r = tr * nalgebra::Vector3::new(f64::from(r.u), f64::from(r.v), 1.0);
            (e[0], e[1], r[0], r[1])
        });
        // Least squares with h₃₃ = 1: the normal equations of the 2n constraints, an 8×8
        // system whatever the count (square and exact for a minimal sample).
        let mut ata = nalgebra::SMatrix::<f64, 8, 8>::zeros();
        let mut atb = nalgebra::SVector::<f64, 8>::zeros();
        for (x, y, u, v) in normalised {
            for (row, rhs) in [
                ([x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y], u),
                ([0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y], v),
            ] {
                let a = nalgebra::SVector::<f64, 8>::from(row);
                ata += a * a.transpose();
                atb += a * rhs;
            }
        }
        // Collinear points (or coincident ones) leave it singular: no one map.
        let x = ata.cholesky()?.solve(&atb);
        let hn = nalgebra::Matrix3::new(x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], 1.0);
        let h = tr.try_inverse()? * hn * te;
        // Sign fixed so the ego points map in front (positive w).
        let w = |p: PixelPoint| h[(2, 0)] * f64::from(p.u) + h[(2, 1)] * f64::from(p.v) + h[(2, 2)];
        let h = if w(pairs[0].0) < 0.0 { -h } else { h };
        h.iter().all(|x| x.is_finite()).then_some(Self { h })
    }

    fn apply(&self, p: PixelPoint) -> PixelPoint {
        let q = self.h * nalgebra::Vector3::new(f64::from(p.u), f64::from(p.v), 1.0);
        PixelPoint {
            u: (q[0] / q[2]) as f32,
            v: (q[1] / q[2]) as f32,
        }
    }

    fn jacobian(&self, p: PixelPoint) -> Option<[[f32; 2]; 2]> {
        let h = &self.h;
        let (x, y) = (f64::from(p.u), f64::from(p.v));
        let w = h[(2, 0)] * x + h[(2, 1)] * y + h[(2, 2)];
        if w <= 1e-12 {
            return None;
        }
        let u = (h[(0, 0)] * x + h[(0, 1)] * y + h[(0, 2)]) / w;
        let v = (h[(1, 0)] * x + h[(1, 1)] * y + h[(1, 2)]) / w;
        let d = |r: usize, c: usize, m: f64| ((h[(r, c)] - m * h[(2, c)]) / w) as f32;
        Some([[d(0, 0, u), d(0, 1, u)], [d(1, 0, v), d(1, 1, v)]])
    }
}

/// Limits on the maps worth trying: two views of a table top from above.
#[derive(Debug, Clone, Copy)]
pub(crate) struct MapLimits {
    /// Robot pixels per ego pixel (geometric mean of the two stretches).
    pub scale: (f32, f32),
    /// Largest ratio of the two stretches (a grazing view foreshortens one direction).
    pub max_anisotropy: f32,
}

impl MapLimits {
    /// Whether the map is plausible at every one of `points` (ego pixels).
    fn admits(&self, map: &impl PlaneMap, points: &[PixelPoint]) -> bool {
        points.iter().all(|&p| {
            let Some([[a, b], [c, d]]) = map.jacobian(p) else {
                return false;
            };
            // Both views look down on the surface: the map keeps orientation.
            let det = a * d - b * c;
            if det.is_nan() || det <= 0.0 {
                return false;
            }
            // The two stretches (singular values) s₁ ≥ s₂: s₁s₂ = det, s₁² + s₂² = ‖J‖².
            let frobenius = a * a + b * b + c * c + d * d;
            let root = (frobenius * frobenius - 4.0 * det * det).max(0.0).sqrt();
            let (big, small) = (
                ((frobenius + root) / 2.0).sqrt(),
                ((frobenius - root) / 2.0).max(0.0).sqrt(),
            );
            small > 0.0
                && big / small <= self.max_anisotropy
                && (self.scale.0..=self.scale.1).contains(&det.sqrt())
        })
    }
}

/// One hypothesis's context: what the other ego objects could be in the robot view.
pub(crate) struct Transfer<'a> {
    /// `sims[ego][robot]`: appearance similarity.
    pub sims: &'a [Vec<f32>],
    /// The other ego objects with the robot objects they may match.
    pub pool: &'a [(usize, Vec<usize>)],
    pub ego: &'a [PixelPoint],
    pub robot: &'a [PixelPoint],
    /// Whether two robot objects are different objects.
    pub distinct: &'a dyn Fn(usize, usize) -> bool,
    /// A match contributes its similarity above this.
    pub min_sim: f32,
    /// … plus this for landing where the map sends it at all.
    pub inlier_gain: f32,
    /// A mapped ego object lands on a robot object within this many robot pixels.
    pub tol_px: f32,
    pub limits: MapLimits,
    /// Object areas in pixels, ego and robot (indexed like `ego` and `robot`).
    pub ego_area: &'a [f32],
    pub robot_area: &'a [f32],
    /// A pair fits a map only if the robot object's area is within this factor of the ego
    /// object's area times the map's area scale there; 0 turns the check off.
    pub max_area_ratio: f32,
    /// Footprint radii on the plane, ego and robot (indexed like `ego` and `robot`), where the
    /// objects were placed on it: a pair fits a plane map only if the robot object's radius is
    /// within `max_width_ratio` of the ego object's times the map's scale.
    pub widths: Option<(&'a [f32], &'a [f32])>,
    pub max_width_ratio: f32,
}

/// Whether `ratio` lies within `factor` of 1, either way.
fn within_factor(ratio: f32, factor: f32) -> bool {
    (1.0 / factor..=factor).contains(&ratio)
}

/// The best map found for a hypothesis.
#[derive(Debug, Clone, Default)]
pub(crate) struct ContextFit {
    /// Sum of the context matches' gains.
    pub score: f32,
    /// Context pairs (ego object, robot object) the map explains.
    pub pairs: Vec<(usize, usize)>,
}

impl Transfer<'_> {
    /// The best-supported map of model `M` sending ego object `gazed` onto robot object
    /// `target`.
    pub(crate) fn fit<M: PlaneMap>(
        &self,
        gazed: usize,
        target: usize,
        views: &M::Views,
    ) -> ContextFit {
        let anchor = (self.ego[gazed], self.robot[target]);
        let flat: Vec<(usize, usize)> = self
            .pool
            .iter()
            .flat_map(|(i, js)| js.iter().map(move |&j| (*i, j)))
            .filter(|&(_, j)| (self.distinct)(j, target))
            .collect();
        // Where a map must be plausible: at every ego object it could move.
        let mut at: Vec<PixelPoint> = vec![anchor.0];
        at.extend(self.pool.iter().map(|(i, _)| self.ego[*i]));
        let mut best = ContextFit::default();
        let mut sample = vec![anchor];
        self.enumerate::<M>(
            &flat,
            0,
            &mut sample,
            &mut vec![(gazed, target)],
            &at,
            views,
            &mut best,
        );
        // Refit on everything the best map explains: a minimal sample carries all its noise.
        if best.pairs.len() >= M::SAMPLE {
            let mut pairs = vec![anchor];
            pairs.extend(
                best.pairs
                    .iter()
                    .map(|&(i, j)| (self.ego[i], self.robot[j])),
            );
            if let Some(map) = M::fit(&pairs, views)
                .filter(|m| self.keeps_anchor(m, anchor, &at) && self.sized_alike(m, gazed, target))
            {
                let refit = self.score(&map, target);
                if refit.score > best.score {
                    best = refit;
                }
            }
        }
        best
    }

    /// Every minimal sample (the anchor, `used[0]`, and `M::SAMPLE − 1` pairs of `flat` from
    /// `from` on, no ego or robot object twice): fit, check, score, keep the best.
    #[allow(clippy::too_many_arguments)]
    fn enumerate<M: PlaneMap>(
        &self,
        flat: &[(usize, usize)],
        from: usize,
        sample: &mut Vec<(PixelPoint, PixelPoint)>,
        used: &mut Vec<(usize, usize)>,
        at: &[PixelPoint],
        views: &M::Views,
        best: &mut ContextFit,
    ) {
        if sample.len() == M::SAMPLE {
            if let Some(map) = M::fit(sample, views).filter(|m| {
                m.plausible(&self.limits, at)
                    && used.iter().all(|&(i, j)| self.sized_alike(m, i, j))
            }) {
                let fit = self.score(&map, used[0].1);
                if fit.score > best.score {
                    *best = fit;
                }
            }
            return;
        }
        for (k, &(i, j)) in flat.iter().enumerate().skip(from) {
            if used
                .iter()
                .any(|&(ui, uj)| ui == i || !(self.distinct)(uj, j))
            {
                continue;
            }
            sample.push((self.ego[i], self.robot[j]));
            used.push((i, j));
            self.enumerate::<M>(flat, k + 1, sample, used, at, views, best);
            used.pop();
            sample.pop();
        }
    }

    /// A refitted map is only this hypothesis's if it still sends the gazed object onto it.
    fn keeps_anchor(
        &self,
        map: &impl PlaneMap,
        anchor: (PixelPoint, PixelPoint),
        at: &[PixelPoint],
    ) -> bool {
        let p = map.apply(anchor.0);
        let d2 = (p.u - anchor.1.u).powi(2) + (p.v - anchor.1.v).powi(2);
        d2 < self.tol_px * self.tol_px && map.plausible(&self.limits, at)
    }

    /// Whether robot object `j` has about the size the map gives ego object `i`: a map that
    /// sends a small fruit onto a floor tile four times its mapped size does not explain it.
    /// Objects stand above the table, so areas agree only within `max_area_ratio`; on the
    /// plane their widths agree closely (within `max_width_ratio`): a bottle's cap, which a
    /// cup's rim seen from above resembles, is half the cup's width.
    fn sized_alike(&self, map: &impl PlaneMap, i: usize, j: usize) -> bool {
        if let (Some((ego, robot)), Some(scale)) = (self.widths, map.plane_scale())
            && self.max_width_ratio > 0.0
        {
            let ratio = robot[j] / (scale * ego[i]).max(f32::MIN_POSITIVE);
            if !within_factor(ratio, self.max_width_ratio) {
                return false;
            }
        }
        if self.max_area_ratio <= 0.0 {
            return true;
        }
        let Some([[a, b], [c, d]]) = map.jacobian(self.ego[i]) else {
            return false;
        };
        let ratio =
            self.robot_area[j] / ((a * d - b * c) * self.ego_area[i]).max(f32::MIN_POSITIVE);
        within_factor(ratio, self.max_area_ratio)
    }

    /// The context a map explains, one robot object per ego object and vice versa. A map that
    /// does not send the gazed object onto the hypothesis explains nothing.
    fn score(&self, map: &impl PlaneMap, target: usize) -> ContextFit {
        let tol2 = self.tol_px * self.tol_px;
        let mut gains: Vec<(f32, usize, usize)> = Vec::new();
        for (i, js) in self.pool {
            let p = map.apply(self.ego[*i]);
            for &j in js {
                if !(self.distinct)(j, target) {
                    continue;
                }
                let r = self.robot[j];
                let d2 = (p.u - r.u).powi(2) + (p.v - r.v).powi(2);
                if d2 < tol2 && self.sized_alike(map, *i, j) {
                    let gain =
                        (self.sims[*i][j] - self.min_sim + self.inlier_gain) * (1.0 - d2 / tol2);
                    gains.push((gain, *i, j));
                }
            }
        }
        gains.sort_by(|a, b| b.0.total_cmp(&a.0));
        let mut fit = ContextFit::default();
        for (gain, i, j) in gains {
            if fit
                .pairs
                .iter()
                .all(|&(pi, pj)| pi != i && (self.distinct)(pj, j))
            {
                fit.score += gain;
                fit.pairs.push((i, j));
            }
        }
        fit
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    fn p(u: f32, v: f32) -> PixelPoint {
        PixelPoint { u, v }
    }

    fn different(a: usize, b: usize) -> bool {
        a != b
    }

    /// The context of five ego objects of 100 px each: objects are different objects when their
    /// indices differ, a match needs 0.6, lands within 20 px.
    pub(crate) fn context<'a>(
        sims: &'a [Vec<f32>],
        pool: &'a [(usize, Vec<usize>)],
        ego: &'a [PixelPoint],
        robot: &'a [PixelPoint],
        robot_area: &'a [f32],
        max_area_ratio: f32,
    ) -> Transfer<'a> {
        Transfer {
            sims,
            pool,
            ego,
            robot,
            distinct: &different,
            min_sim: 0.6,
            inlier_gain: 0.1,
            tol_px: 20.0,
            limits: MapLimits {
                scale: (0.5, 8.0),
                max_anisotropy: 4.0,
            },
            ego_area: &[100.0; 5],
            robot_area,
            max_area_ratio,
            widths: None,
            max_width_ratio: 0.0,
        }
    }

    /// The ego layout seen by a robot across the table: turned half round, twice the size.
    fn robot_of(e: PixelPoint) -> PixelPoint {
        p(600.0 - 2.0 * e.u, 400.0 - 1.5 * e.v)
    }

    #[test]
    fn distances_pick_the_twin_that_orientation_cannot() {
        // Ego: the gazed cup (0) and its twin (1) both left of a line of three anchors, the
        // twin a little further along it.
        let ego = [
            p(100.0, 100.0),
            p(100.0, 140.0),
            p(160.0, 90.0),
            p(170.0, 150.0),
            p(220.0, 120.0),
        ];
        let mut robot: Vec<PixelPoint> = ego.iter().map(|&e| robot_of(e)).collect();
        // Robot object 5: a hand above the table that looks like anchor 2.
        robot.push(p(30.0, 30.0));
        let n = robot.len();
        // Twins look the same; anchors match themselves (and the hand looks like anchor 2).
        let mut sims = vec![vec![0.0; n]; ego.len()];
        for (e, row) in sims.iter_mut().enumerate() {
            row[e] = 0.9;
        }
        sims[0][1] = 0.9;
        sims[1][0] = 0.9;
        sims[2][5] = 0.9;
        let pool: Vec<(usize, Vec<usize>)> =
            vec![(1, vec![0, 1]), (2, vec![2, 5]), (3, vec![3]), (4, vec![4])];
        // robot_of scales areas by 2 × 1.5 = 3.
        let transfer = context(&sims, &pool, &ego, &robot, &[300.0; 6], 2.0);
        let right = transfer.fit::<Affine>(0, 0, &());
        let wrong = transfer.fit::<Affine>(0, 1, &());
        assert_eq!(right.pairs.len(), 4, "{right:?}");
        assert!(right.pairs.contains(&(1, 1)) && right.pairs.contains(&(2, 2)));
        assert!(right.score > wrong.score + 0.3, "{right:?} vs {wrong:?}");
        // An affine view is a homography too, and four context objects are enough to fix one.
        let right = transfer.fit::<Homography>(0, 0, &());
        let wrong = transfer.fit::<Homography>(0, 1, &());
        assert_eq!(right.pairs.len(), 4, "{right:?}");
        assert!(right.score > wrong.score + 0.3, "{right:?} vs {wrong:?}");
    }

    #[test]
    fn a_landing_object_of_the_wrong_size_is_not_explained() {
        // Four anchors and the gazed cup (0); robot object 5, a floor tile four times the size
        // the map gives anchor 4, lies where anchor 4 maps to, and anchor 4 itself is missing.
        let ego = [
            p(100.0, 100.0),
            p(160.0, 90.0),
            p(170.0, 150.0),
            p(220.0, 120.0),
            p(130.0, 180.0),
        ];
        let mut robot: Vec<PixelPoint> = ego[..4].iter().map(|&e| robot_of(e)).collect();
        robot.push(p(0.0, 0.0)); // unused slot 4
        robot.push(robot_of(ego[4]));
        let mut sims = vec![vec![0.0; robot.len()]; ego.len()];
        for (e, row) in sims.iter_mut().enumerate().take(4) {
            row[e] = 0.9;
        }
        sims[4][5] = 0.9;
        let pool: Vec<(usize, Vec<usize>)> =
            vec![(1, vec![1]), (2, vec![2]), (3, vec![3]), (4, vec![5])];
        // robot_of scales areas by 2 × 1.5 = 3.
        let robot_area = [300.0, 300.0, 300.0, 300.0, 300.0, 1200.0];
        let fit = |max_area_ratio: f32| {
            context(&sims, &pool, &ego, &robot, &robot_area, max_area_ratio).fit::<Affine>(
                0,
                0,
                &(),
            )
        };
        assert_eq!(fit(0.0).pairs.len(), 4, "the check off: the tile counts");
        let checked = fit(2.0);
        assert_eq!(checked.pairs.len(), 3, "{checked:?}");
        assert!(!checked.pairs.contains(&(4, 5)));
    }

    /// A perspective view of the ego layout: nearer rows larger, as from a camera looking down.
    fn perspective(e: PixelPoint) -> PixelPoint {
        let w = 1.0 + 0.002 * e.v;
        p((600.0 - 2.0 * e.u) / w, (400.0 - 1.5 * e.v) / w)
    }

    #[test]
    fn a_homography_recovers_a_perspective_view_exactly() {
        let ego = [
            p(100.0, 100.0),
            p(220.0, 90.0),
            p(240.0, 210.0),
            p(90.0, 230.0),
            p(160.0, 150.0),
        ];
        let pairs: Vec<_> = ego.iter().map(|&e| (e, perspective(e))).collect();
        let h = Homography::fit(&pairs[..4], &()).unwrap();
        let a = Affine::fit(&pairs[..4], &()).unwrap();
        let err = |m: &dyn Fn(PixelPoint) -> PixelPoint| {
            let (e, r) = pairs[4];
            let q = m(e);
            ((q.u - r.u).powi(2) + (q.v - r.v).powi(2)).sqrt()
        };
        assert!(err(&|e| h.apply(e)) < 0.01, "{}", err(&|e| h.apply(e)));
        // The affine stand-in misses by pixels: what the homography is for.
        assert!(err(&|e| a.apply(e)) > 2.0, "{}", err(&|e| a.apply(e)));
        let limits = MapLimits {
            scale: (0.5, 8.0),
            max_anisotropy: 4.0,
        };
        assert!(limits.admits(&h, &ego));
        // Least squares over more pairs than a sample still recovers it.
        let all = Homography::fit(&pairs, &()).unwrap();
        assert!(err(&|e| all.apply(e)) < 0.01);
    }

    #[test]
    fn collinear_pairs_fix_no_homography() {
        let pairs: Vec<_> = (0..5)
            .map(|k| p(10.0 * k as f32, 5.0 * k as f32))
            .map(|e| (e, perspective(e)))
            .collect();
        assert!(Homography::fit(&pairs, &()).is_none());
        assert!(
            Homography::fit(&pairs[..3], &()).is_none(),
            "three pairs fix none"
        );
    }

    #[test]
    fn a_mirrored_layout_is_not_a_view_from_above() {
        let ego = [p(0.0, 0.0), p(100.0, 0.0), p(0.0, 100.0)];
        let mirrored = [p(0.0, 0.0), p(-100.0, 0.0), p(0.0, 100.0)];
        let pairs: Vec<_> = ego.iter().copied().zip(mirrored).collect();
        let map = Affine::fit(&pairs, &()).unwrap();
        let limits = MapLimits {
            scale: (0.1, 10.0),
            max_anisotropy: 10.0,
        };
        assert!(!limits.admits(&map, &ego));
        let turned: Vec<_> = ego.iter().map(|&e| (e, robot_of(e))).collect();
        assert!(limits.admits(&Affine::fit(&turned, &()).unwrap(), &ego));
    }
}
