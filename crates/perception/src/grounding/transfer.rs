//! View transfer: the ego view's table-top layout mapped into the robot view, as scene context
//! for one hypothesis.
//!
//! Objects on one surface seen by two cameras are related by a plane homography. Over a table
//! top an affine map is close to it (object centroids stand above the plane, which costs more
//! than the perspective term), and three pairs fix one. For a hypothesis (gazed ego object →
//! one robot object), every affine map through it and two more appearance-compatible pairs is
//! tried, and the map under which the most other ego objects land on a robot object that looks
//! like them wins. A table holds few objects, so the minimal samples are enumerated rather than
//! drawn (RANSAC without the randomness). The winner's inliers are refitted by least squares
//! and scored again.
//!
//! Unlike triangle orientations, distances tell apart two look-alikes that sit on the same side
//! of every other object; unlike a fit over all matches, a robot hand held above the table (no
//! planar map explains it) is simply an outlier.

use gaze2act_messages::PixelPoint;

/// A least-squares affine map between two views' points.
#[derive(Debug, Clone)]
pub(crate) struct Affine {
    /// Rows `[a, b, c]`: `x' = a·u + b·v + c`, then `y'`.
    rows: [[f32; 3]; 2],
    /// Centre subtracted before fitting (conditioning).
    centre: (f32, f32),
}

impl Affine {
    /// The least-squares map of at least three pairs; `None` when they are collinear.
    pub(crate) fn fit(pairs: &[(PixelPoint, PixelPoint)]) -> Option<Self> {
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

    pub(crate) fn apply(&self, p: PixelPoint) -> PixelPoint {
        let (u, v) = (p.u - self.centre.0, p.v - self.centre.1);
        let [a, b] = &self.rows;
        PixelPoint {
            u: a[0] * u + a[1] * v + a[2],
            v: b[0] * u + b[1] * v + b[2],
        }
    }

    /// The linear part's singular values, largest first.
    fn stretches(&self) -> (f32, f32) {
        let [a, b] = &self.rows;
        let m = nalgebra::Matrix2::new(a[0], a[1], b[0], b[1]);
        let s = m.singular_values();
        (s[0].max(s[1]), s[0].min(s[1]))
    }

    fn determinant(&self) -> f32 {
        let [a, b] = &self.rows;
        a[0] * b[1] - a[1] * b[0]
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
    fn admits(&self, map: &Affine) -> bool {
        // Both views look down on the surface: the map keeps orientation.
        let det = map.determinant();
        if det.is_nan() || det <= 0.0 {
            return false;
        }
        let (big, small) = map.stretches();
        let scale = det.sqrt();
        small > 0.0
            && big / small <= self.max_anisotropy
            && (self.scale.0..=self.scale.1).contains(&scale)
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
    /// The best-supported map sending ego object `gazed` onto robot object `target`.
    pub(crate) fn fit(&self, gazed: usize, target: usize) -> ContextFit {
        let anchor = (self.ego[gazed], self.robot[target]);
        let flat: Vec<(usize, usize)> = self
            .pool
            .iter()
            .flat_map(|(i, js)| js.iter().map(move |&j| (*i, j)))
            .filter(|&(_, j)| (self.distinct)(j, target))
            .collect();
        let mut best = ContextFit::default();
        for (a, &(ia, ja)) in flat.iter().enumerate() {
            for &(ib, jb) in &flat[a + 1..] {
                if ia == ib || !(self.distinct)(ja, jb) {
                    continue;
                }
                let sample = [
                    anchor,
                    (self.ego[ia], self.robot[ja]),
                    (self.ego[ib], self.robot[jb]),
                ];
                let Some(map) = Affine::fit(&sample).filter(|m| self.limits.admits(m)) else {
                    continue;
                };
                let fit = self.score(&map, target);
                if fit.score > best.score {
                    best = fit;
                }
            }
        }
        // Refit on everything the best map explains: three pairs carry all their noise.
        if best.pairs.len() >= 3 {
            let mut pairs = vec![anchor];
            pairs.extend(
                best.pairs
                    .iter()
                    .map(|&(i, j)| (self.ego[i], self.robot[j])),
            );
            if let Some(map) = Affine::fit(&pairs).filter(|m| self.limits.admits(m)) {
                let refit = self.score(&map, target);
                if refit.score > best.score {
                    best = refit;
                }
            }
        }
        best
    }

    /// The context a map explains, one robot object per ego object and vice versa. A map that
    /// does not send the gazed object onto the hypothesis explains nothing.
    fn score(&self, map: &Affine, target: usize) -> ContextFit {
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
                if d2 < tol2 {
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
mod tests {
    use super::*;

    fn p(u: f32, v: f32) -> PixelPoint {
        PixelPoint { u, v }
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
        let distinct = |a: usize, b: usize| a != b;
        let transfer = Transfer {
            sims: &sims,
            pool: &pool,
            ego: &ego,
            robot: &robot,
            distinct: &distinct,
            min_sim: 0.6,
            inlier_gain: 0.1,
            tol_px: 20.0,
            limits: MapLimits {
                scale: (0.5, 8.0),
                max_anisotropy: 4.0,
            },
        };
        let right = transfer.fit(0, 0);
        let wrong = transfer.fit(0, 1);
        assert_eq!(right.pairs.len(), 4, "{right:?}");
        assert!(right.pairs.contains(&(1, 1)) && right.pairs.contains(&(2, 2)));
        assert!(right.score > wrong.score + 0.3, "{right:?} vs {wrong:?}");
    }

    #[test]
    fn a_mirrored_layout_is_not_a_view_from_above() {
        let ego = [p(0.0, 0.0), p(100.0, 0.0), p(0.0, 100.0)];
        let mirrored = [p(0.0, 0.0), p(-100.0, 0.0), p(0.0, 100.0)];
        let pairs: Vec<_> = ego.iter().copied().zip(mirrored).collect();
        let map = Affine::fit(&pairs).unwrap();
        let limits = MapLimits {
            scale: (0.1, 10.0),
            max_anisotropy: 10.0,
        };
        assert!(!limits.admits(&map));
        let turned: Vec<_> = ego.iter().map(|&e| (e, robot_of(e))).collect();
        assert!(limits.admits(&Affine::fit(&turned).unwrap()));
    }
}
