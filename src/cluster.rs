//! Target clustering and cluster assignment (paper §III-A, MODEL.md §6).
//!
//! Input: each target's current estimated position and its Kalman prediction
//! `K` steps ahead. Displacement and travel angle go from the first to the
//! second. The algorithm, fully deterministic (targets and groups are visited in
//! index order, ties go to the lower index):
//!
//! 1. *Split.* Start with one group of every target. While some group has a
//!    member farther than `d_g` from the group's centroid (of predicted
//!    positions), the farthest such member leaves to start a group of its own.
//! 2. *Merge.* While two groups have centroids closer than `d_g` and mean travel
//!    angles (the angle of the mean displacement) differing by less than `Δ_g`,
//!    the pair with the lowest indices merges. A group whose mean displacement
//!    is shorter than [`STILL_DISPLACEMENT`] has no meaningful angle and is
//!    compatible with any other.
//!
//! Assignment: agents in planning order take the nearest group (horizontal
//! distance from the agent to the centroid of the group's *current* estimates)
//! not yet taken; once every group is taken, an agent takes the group with the
//! most castaways (ties: the nearer, then the lower index).
//!
//! *Cover-all* assignment (`clustering.cover_all`, [`assign_cover_all`]), beyond
//! the paper: the same first pass, then no group is left without a drone and
//! spare drones go where they lower the objective most:
//! - with more groups than drones, every group left untaken joins the cluster
//!   of the drone nearest to its centroid (so one drone's MPC problem holds
//!   several groups and trades them off);
//! - with more drones than groups, each spare drone, in planning order, joins
//!   the group with the largest `S_g / (n_g (n_g + 1))`, where `S_g` is the sum
//!   of the group's fused `tr(P)` and `n_g` the drones it has: if information
//!   from `n` drones adds, a group's covariance sum scales as `S_g / n_g`, and
//!   one more drone lowers it by that amount (ties: the nearer, then the lower
//!   index).

/// Mean displacements shorter than this (m) carry no travel direction.
pub const STILL_DISPLACEMENT: f64 = 1e-3;

/// One target as seen by the clustering.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClusterInput {
    pub current: [f64; 2],
    pub predicted: [f64; 2],
}

/// Groups of target indices, each sorted, groups ordered by their smallest member.
pub fn cluster_targets(targets: &[ClusterInput], distance: f64, angle_deg: f64) -> Vec<Vec<usize>> {
    if targets.is_empty() {
        return Vec::new();
    }
    let mut groups: Vec<Vec<usize>> = vec![(0..targets.len()).collect()];
    // 1. Split.
    loop {
        let mut split: Option<(usize, usize)> = None;
        for (g, members) in groups.iter().enumerate() {
            if members.len() < 2 {
                continue;
            }
            let c = centroid(members.iter().map(|&j| targets[j].predicted));
            let mut far: Option<(usize, f64)> = None;
            for (pos, &j) in members.iter().enumerate() {
                let d = dist(targets[j].predicted, c);
                if d > distance && far.is_none_or(|(_, fd)| d > fd) {
                    far = Some((pos, d));
                }
            }
            if let Some((pos, _)) = far {
                split = Some((g, pos));
                break;
            }
        }
        match split {
            Some((g, pos)) => {
                let j = groups[g].remove(pos);
                groups.push(vec![j]);
            }
            None => break,
        }
    }
    // 2. Merge.
    let max_angle = angle_deg.to_radians();
    loop {
        let mut pair: Option<(usize, usize)> = None;
        'outer: for a in 0..groups.len() {
            for b in a + 1..groups.len() {
                let ca = centroid(groups[a].iter().map(|&j| targets[j].predicted));
                let cb = centroid(groups[b].iter().map(|&j| targets[j].predicted));
                if dist(ca, cb) < distance
                    && angles_compatible(targets, &groups[a], &groups[b], max_angle)
                {
                    pair = Some((a, b));
                    break 'outer;
                }
            }
        }
        match pair {
            Some((a, b)) => {
                let moved = groups.remove(b);
                groups[a].extend(moved);
                groups[a].sort_unstable();
            }
            None => break,
        }
    }
    for g in &mut groups {
        g.sort_unstable();
    }
    groups.sort_by_key(|g| g[0]);
    groups
}

fn mean_displacement(targets: &[ClusterInput], members: &[usize]) -> [f64; 2] {
    let n = members.len() as f64;
    let (mut dx, mut dy) = (0.0, 0.0);
    for &j in members {
        dx += targets[j].predicted[0] - targets[j].current[0];
        dy += targets[j].predicted[1] - targets[j].current[1];
    }
    [dx / n, dy / n]
}

fn angles_compatible(targets: &[ClusterInput], a: &[usize], b: &[usize], max_angle: f64) -> bool {
    let da = mean_displacement(targets, a);
    let db = mean_displacement(targets, b);
    if da[0].hypot(da[1]) < STILL_DISPLACEMENT || db[0].hypot(db[1]) < STILL_DISPLACEMENT {
        return true;
    }
    let diff = (da[1].atan2(da[0]) - db[1].atan2(db[0])).rem_euclid(std::f64::consts::TAU);
    let diff = diff.min(std::f64::consts::TAU - diff);
    diff < max_angle
}

pub fn centroid(points: impl Iterator<Item = [f64; 2]>) -> [f64; 2] {
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
    for p in points {
        sx += p[0];
        sy += p[1];
        n += 1.0;
    }
    if n == 0.0 {
        [0.0, 0.0]
    } else {
        [sx / n, sy / n]
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Assigns a group to each agent: `result[agent] = group index`.
/// `agent_xy[agent]` is the agent's horizontal position; `order` the planning order.
pub fn assign_groups(
    groups: &[Vec<usize>],
    targets: &[ClusterInput],
    agent_xy: &[[f64; 2]],
    order: &[usize],
) -> Vec<usize> {
    let centroids: Vec<[f64; 2]> = groups
        .iter()
        .map(|g| centroid(g.iter().map(|&j| targets[j].current)))
        .collect();
    let mut taken = vec![false; groups.len()];
    let mut out = vec![0; agent_xy.len()];
    for &a in order {
        let p = agent_xy[a];
        let free = (0..groups.len()).filter(|&g| !taken[g]).min_by(|&x, &y| {
            dist(p, centroids[x])
                .total_cmp(&dist(p, centroids[y]))
                .then(x.cmp(&y))
        });
        let g = match free {
            Some(g) => g,
            None => (0..groups.len())
                .min_by(|&x, &y| {
                    groups[y]
                        .len()
                        .cmp(&groups[x].len())
                        .then(dist(p, centroids[x]).total_cmp(&dist(p, centroids[y])))
                        .then(x.cmp(&y))
                })
                .unwrap_or(0),
        };
        taken[g] = true;
        out[a] = g;
    }
    out
}

/// Cover-all assignment (see the module docs): `result[agent]` lists the
/// groups in the agent's cluster, its own first. `traces[j]` is target `j`'s
/// fused `tr(P)`.
pub fn assign_cover_all(
    groups: &[Vec<usize>],
    targets: &[ClusterInput],
    traces: &[f64],
    agent_xy: &[[f64; 2]],
    order: &[usize],
) -> Vec<Vec<usize>> {
    let centroids: Vec<[f64; 2]> = groups
        .iter()
        .map(|g| centroid(g.iter().map(|&j| targets[j].current)))
        .collect();
    let mut drones = vec![0usize; groups.len()];
    let mut out: Vec<Vec<usize>> = vec![Vec::new(); agent_xy.len()];
    let mut spare = Vec::new();
    for &a in order {
        let p = agent_xy[a];
        let free = (0..groups.len())
            .filter(|&g| drones[g] == 0)
            .min_by(|&x, &y| {
                dist(p, centroids[x])
                    .total_cmp(&dist(p, centroids[y]))
                    .then(x.cmp(&y))
            });
        match free {
            Some(g) => {
                drones[g] = 1;
                out[a].push(g);
            }
            None => spare.push(a),
        }
    }
    // More groups than drones: each untaken group joins the nearest drone.
    for g in 0..groups.len() {
        if drones[g] > 0 {
            continue;
        }
        let nearest = order.iter().copied().min_by(|&x, &y| {
            dist(agent_xy[x], centroids[g])
                .total_cmp(&dist(agent_xy[y], centroids[g]))
                .then(x.cmp(&y))
        });
        if let Some(a) = nearest {
            out[a].push(g);
        }
    }
    // More drones than groups: the largest marginal reduction S_g / (n_g (n_g + 1)).
    let sums: Vec<f64> = groups
        .iter()
        .map(|g| g.iter().map(|&j| traces[j]).sum())
        .collect();
    for a in spare {
        let p = agent_xy[a];
        let gain = |g: usize| {
            let n = drones[g] as f64;
            sums[g] / (n * (n + 1.0))
        };
        let best = (0..groups.len()).min_by(|&x, &y| {
            gain(y)
                .total_cmp(&gain(x))
                .then(dist(p, centroids[x]).total_cmp(&dist(p, centroids[y])))
                .then(x.cmp(&y))
        });
        if let Some(g) = best {
            drones[g] += 1;
            out[a].push(g);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(cx: f64, cy: f64, px: f64, py: f64) -> ClusterInput {
        ClusterInput {
            current: [cx, cy],
            predicted: [px, py],
        }
    }

    #[test]
    fn a_far_target_splits_off() {
        // Two targets together, one 30 m away, all drifting +x.
        let ts = [
            t(0.0, 0.0, 1.0, 0.0),
            t(2.0, 0.0, 3.0, 0.0),
            t(30.0, 0.0, 31.0, 0.0),
        ];
        // Centroid of predictions (11.67, 0): target 2 is 19.3 m away, the farthest.
        let g = cluster_targets(&ts, 10.0, 45.0);
        assert_eq!(g, vec![vec![0, 1], vec![2]]);
    }

    #[test]
    fn split_targets_with_the_same_heading_merge_and_opposite_ones_do_not() {
        // Four targets at x = 0 and two at x = 10 (d_g = 6): the two split off one
        // at a time (6.7 m, then 8 m from the shrinking centroid), and then merge
        // with each other, being 0 m apart, when their headings agree.
        let mut same: Vec<ClusterInput> = (0..4).map(|_| t(-1.0, 0.0, 0.0, 0.0)).collect();
        same.push(t(9.0, 0.0, 10.0, 0.0));
        same.push(t(9.0, 0.0, 10.0, 0.0));
        assert_eq!(
            cluster_targets(&same, 6.0, 45.0),
            vec![vec![0, 1, 2, 3], vec![4, 5]]
        );
        let mut opposite = same.clone();
        opposite[5] = t(11.0, 0.0, 10.0, 0.0);
        assert_eq!(
            cluster_targets(&opposite, 6.0, 45.0),
            vec![vec![0, 1, 2, 3], vec![4], vec![5]]
        );
    }

    #[test]
    fn agents_take_nearest_free_group_then_the_largest() {
        let ts = [
            t(0.0, 0.0, 0.0, 0.0),
            t(1.0, 0.0, 1.0, 0.0),
            t(50.0, 0.0, 50.0, 0.0),
        ];
        let groups = vec![vec![0, 1], vec![2]];
        let a = assign_groups(
            &groups,
            &ts,
            &[[45.0, 0.0], [40.0, 0.0], [49.0, 0.0]],
            &[0, 1, 2],
        );
        assert_eq!(a, vec![1, 0, 0]);
    }

    #[test]
    fn cover_all_gives_every_group_a_drone() {
        // Three groups, one drone: it keeps the nearest and adds the others.
        let ts = [
            t(0.0, 0.0, 0.0, 0.0),
            t(50.0, 0.0, 50.0, 0.0),
            t(100.0, 0.0, 100.0, 0.0),
        ];
        let groups = vec![vec![0], vec![1], vec![2]];
        let a = assign_cover_all(&groups, &ts, &[1.0; 3], &[[60.0, 0.0]], &[0]);
        assert_eq!(a, vec![vec![1, 0, 2]]);
        // Two drones: the untaken group 2 joins the drone nearer to it (agent 1).
        let a = assign_cover_all(&groups, &ts, &[1.0; 3], &[[0.0, 0.0], [40.0, 0.0]], &[0, 1]);
        assert_eq!(a, vec![vec![0], vec![1, 2]]);
    }

    #[test]
    fn spare_drones_go_where_uncertainty_is_largest() {
        // Two groups, four drones: group 0 holds two targets with tr(P) 1 each
        // (S = 2), group 1 one target with tr(P) 10 (S = 10). After one drone each,
        // the gains are 2/2 = 1 and 10/2 = 5: the third drone joins group 1; then
        // 1 against 10/6 ≈ 1.67: the fourth joins group 1 too. The literal rule
        // would put both spares on the bigger group 0.
        let ts = [
            t(0.0, 0.0, 0.0, 0.0),
            t(1.0, 0.0, 1.0, 0.0),
            t(50.0, 0.0, 50.0, 0.0),
        ];
        let groups = vec![vec![0, 1], vec![2]];
        let agents = [[0.0, 0.0], [50.0, 0.0], [0.0, 1.0], [0.0, 2.0]];
        let a = assign_cover_all(&groups, &ts, &[1.0, 1.0, 10.0], &agents, &[0, 1, 2, 3]);
        assert_eq!(a, vec![vec![0], vec![1], vec![1], vec![1]]);
        assert_eq!(
            assign_groups(&groups, &ts, &agents, &[0, 1, 2, 3]),
            vec![0, 1, 0, 0]
        );
        // With equal uncertainty per target the bigger group gets the first spare.
        let a = assign_cover_all(&groups, &ts, &[5.0, 5.0, 5.0], &agents, &[0, 1, 2, 3]);
        assert_eq!(a[2], vec![0]);
    }
}
