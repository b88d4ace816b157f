//! Collision avoidance with a control barrier function (paper Section II-F, Eq. cbf_system to
//! closed_form_qp): a 1-D leader-follower barrier (Ames et al.'s adaptive cruise control) along
//! the horizontal line from the follower's base to the nearest point of the leader that the
//! LiDAR sees.
//!
//! # The obstacle point
//!
//! [`Cbf::observe`] takes each LiDAR cloud (10 Hz). Every point is moved from the LiDAR frame
//! into the base frame B and kept only inside the [`CropBox`] ahead of the robot; the self
//! filter then drops points on the robot's own body (its collision primitives at the current
//! joint angles, [`SelfShape`], inflated by `self_margin_m`) and, while a rod is attached,
//! points within its radius of the rod's axis (the person's hand at the far end lies there too).
//! Nothing else is dropped: a box beside the legs or just ahead of the head is seen.
//! Of the rest, the point nearest to the base origin in the horizontal plane is the obstacle: the
//! paper finds it by KNN with FLANN, a linear scan is exact and allocates nothing. It is stored
//! in the world frame, so that it stays where it was seen while the robot moves between clouds.
//! The crop runs twice: a slightly wider box tested in f32 without branching over chunks of 64
//! points (the crop rejects nearly all of a cloud, at random, so branches would mispredict),
//! then the exact f64 box on the few candidates, so the result is that of the exact test alone.
//! A fresh cloud with nothing left after filtering clears it; nothing else does: when clouds
//! stop coming for longer than `stale_after_s` the last obstacle still stands and the output
//! says `stale` (stale data never means free space).
//!
//! # The barrier (Eq. cbf_system, H, cbf_jac, lyapunov_values)
//!
//! **Sign convention.** ô is the horizontal unit vector from the base to the obstacle point,
//! r_b = (p_base − p_obstacle)·ô = −‖p_obstacle − p_base‖ is the follower's signed position
//! relative to the leader's nearest point along ô (negative while the follower is behind the
//! leader, as the paper's h ≥ 0 requires), and v_b = ṙ_b = v_base·ô, positive while approaching.
//! The leader's own velocity is taken as zero: the LiDAR gives a point, not its motion, and the
//! next cloud moves it.
//!
//! With y = [r_b, v_b], ẏ = f(y) + g(y) a_b, f = [v_b, 0], g = [0, 1]:
//!
//! - H(y) = −r_b − δ_CBF − T_h v_b − ½ v_b² / a_max; H ≥ 0 means safe: coasting for T_h and
//!   then braking at a_max, the follower stops at least δ_CBF short of the leader.
//! - ∂H/∂y = [−1, −T_h − v_b / a_max]. The paper's Eq. (cbf_jac) prints 0 as the first entry,
//!   but H's definition gives ∂H/∂r_b = −1, and the paper's own L_fH = −v_b (Eq.
//!   lyapunov_values) needs it: with 0, L_fH would be 0.
//! - L_fH = −v_b, L_gH = −T_h − v_b / a_max, Γ = L_fH + α H; the constraint is
//!   Ḣ + αH = Γ + L_gH a_b ≥ 0.
//!
//! # Filtering the nominal acceleration (Eq. closed_form_qp)
//!
//! The paper's closed form a_b* = 0 if Γ ≥ 0, else −Γ / L_gH, is the correction for a follower
//! that would otherwise not accelerate along ô; tandem adds the correction to the admittance
//! acceleration a_nom, so the constraint is evaluated at the nominal instead:
//! Γ' = Γ + L_gH (a_nom·ô), and a_b* = 0 if Γ' ≥ 0, else −Γ' / L_gH. The result
//! a = a_nom + a_b* ô is the acceleration nearest to a_nom that satisfies the constraint, and
//! with a_nom = 0 it is exactly the paper's formula.
//!
//! - L_gH < 0 (v_b > −a_max T_h) is the ordinary case; then a_b* ≤ 0 always: the filter only
//!   ever pushes away from the leader.
//! - L_gH ≥ 0 (v_b ≤ −a_max T_h: already receding at least that fast): H's braking-distance term
//!   then falls as the follower recedes faster, so the constraint could only be restored by
//!   accelerating *towards* the leader, which is never safe. Rule: a_b* = 0 if Γ' ≥ 0; else
//!   a_b* = min(0, −a_max − a_nom·ô), so the total along ô is min(a_nom·ô, −a_max): the strongest
//!   push away the caller's clamp admits, never towards the leader. It is also what the clamped
//!   ordinary branch tends to as L_gH → 0⁻ (there −Γ'/L_gH → −∞).
//!
//! The 1-D model drops the rotation of ô: exactly, v̇_b = a·ô − ‖v_⊥‖² / d, with v_⊥ the velocity
//! across ô and d the distance. The dropped term lowers v_b, so while L_gH < 0 the true Ḣ is at
//! least the modelled one: the model is conservative.
//!
//! The caller clamps the total to ±a_max per component afterwards (the paper's last equation).
//! A pure deceleration along ô of size ≤ a_max passes that clamp untouched, and a clamp that
//! moves the total further from the leader keeps the constraint; so the clamp leaves the
//! constraint unmet only when the needed deceleration along ô exceeds a_max (the leader came
//! closer than a_max can answer), or a large lateral nominal saturates a component.
//!
//! Without an obstacle the nominal passes unchanged and `obstacle` is false; `h`, `gamma` and
//! `distance_m` are then `f64::MAX` (finite, but meaningless: test `obstacle` first).

use crate::compliance::self_shape::SelfShape;
use crate::config::{non_negative, positive};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector2, Vector3};

/// Horizontal offsets shorter than this have no direction [m].
const MIN_DISTANCE_M: f64 = 1e-9;

/// A line segment, e.g. the rod's axis in B.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// One end [m]: for the rod, its mount on the trunk (B).
    pub start: Vector3<f64>,
    /// The other end [m]: for the rod, its far end, where the person holds it (B).
    pub end: Vector3<f64>,
}

impl Segment {
    /// The squared distance from `p` to the nearest point of the segment [m²].
    pub fn distance_squared(&self, p: &Vector3<f64>) -> f64 {
        Capsule::new(self, 0.0).distance_squared(p)
    }
}

/// The crop box ahead of the robot, in B; in the configuration `crop_m = [x from, x to, |y| up
/// to, z from, z to]`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(from = "[f64; 5]", into = "[f64; 5]")]
pub struct CropBox {
    /// Nearest x kept [m].
    pub x_min_m: f64,
    /// Farthest x kept [m].
    pub x_max_m: f64,
    /// Largest |y| kept [m].
    pub half_width_m: f64,
    /// Lowest z kept [m].
    pub z_min_m: f64,
    /// Highest z kept [m].
    pub z_max_m: f64,
}

impl From<[f64; 5]> for CropBox {
    fn from([x_min_m, x_max_m, half_width_m, z_min_m, z_max_m]: [f64; 5]) -> Self {
        Self { x_min_m, x_max_m, half_width_m, z_min_m, z_max_m }
    }
}

impl From<CropBox> for [f64; 5] {
    fn from(c: CropBox) -> Self {
        [c.x_min_m, c.x_max_m, c.half_width_m, c.z_min_m, c.z_max_m]
    }
}

impl CropBox {
    /// Whether `p` (in B) lies inside, bounds included.
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        (self.x_min_m..=self.x_max_m).contains(&p.x)
            && p.y.abs() <= self.half_width_m
            && (self.z_min_m..=self.z_max_m).contains(&p.z)
    }
}

/// Parameters of the barrier and of the cloud processing: the follower configuration's `[cbf]`
/// table. a_max, the braking deceleration H assumes, is the planner's (x axis), given to
/// [`Cbf::new`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CbfParams {
    /// Filter the base acceleration through the barrier.
    pub enabled: bool,
    /// α, the barrier's class-K gain [1/s].
    pub alpha: f64,
    /// T_h, the look-ahead time before braking [s].
    pub horizon_s: f64,
    /// δ_CBF, the distance to keep from the leader [m].
    pub margin_m: f64,
    /// Where obstacles are looked for (B).
    pub crop_m: CropBox,
    /// Points within this distance of the robot's own body (its collision primitives at the
    /// current joint angles, a declared payload included) are the robot's [m].
    pub self_margin_m: f64,
    /// The rod's segment in B, mount then far end (`[]` without a rod) [m].
    pub rod_m: Vec<[f64; 3]>,
    /// Points this close to the rod's axis are the rod's or the hand's [m].
    pub rod_radius_m: f64,
    /// A cloud older than this is stale: its obstacle still stands [s].
    pub stale_after_s: f64,
    /// The LiDAR's pose in B, `[x, y, z, roll, pitch, yaw]` (R = Rz·Ry·Rx), or `[]` for the
    /// model's `lidar` site. A real Go2's mount must be calibrated: its URDF's is known not to
    /// match the clouds [m, rad].
    #[serde(default)]
    pub lidar_mount: Vec<f64>,
}

impl Default for CbfParams {
    fn default() -> Self {
        Self {
            enabled: true,
            alpha: 500.0,
            horizon_s: 0.5,
            margin_m: 0.3,
            crop_m: CropBox::from([0.1, 2.0, 0.6, -0.25, 0.5]),
            self_margin_m: 0.03,
            rod_m: Vec::new(),
            rod_radius_m: 0.08,
            stale_after_s: 0.5,
            lidar_mount: Vec::new(),
        }
    }
}

/// A CBF parameter the barrier is meaningless with.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("cbf.{field} must be {rule}, got {value}")]
pub struct InvalidCbfParam {
    /// The field, as in the configuration.
    pub field: &'static str,
    /// What it must be.
    pub rule: &'static str,
    /// What it is.
    pub value: f64,
}

impl CbfParams {
    /// Rejects parameters the barrier is meaningless with, naming the field.
    pub fn validate(&self) -> Result<(), InvalidCbfParam> {
        let c = &self.crop_m;
        check(positive(self.alpha), "alpha", "positive", self.alpha)?;
        // T_h > 0 keeps L_gH < 0 at rest, where the closed form divides by it.
        check(positive(self.horizon_s), "horizon_s", "positive", self.horizon_s)?;
        check(non_negative(self.margin_m), "margin_m", "non-negative", self.margin_m)?;
        check(c.x_min_m.is_finite(), "crop.x_min_m", "finite", c.x_min_m)?;
        check(
            c.x_max_m.is_finite() && c.x_max_m > c.x_min_m,
            "crop.x_max_m",
            "finite and above crop.x_min_m",
            c.x_max_m,
        )?;
        check(positive(c.half_width_m), "crop.half_width_m", "positive", c.half_width_m)?;
        check(c.z_min_m.is_finite(), "crop.z_min_m", "finite", c.z_min_m)?;
        check(
            c.z_max_m.is_finite() && c.z_max_m > c.z_min_m,
            "crop.z_max_m",
            "finite and above crop.z_min_m",
            c.z_max_m,
        )?;
        check(
            non_negative(self.self_margin_m),
            "self_margin_m",
            "non-negative",
            self.self_margin_m,
        )?;
        check(non_negative(self.rod_radius_m), "rod_radius_m", "non-negative", self.rod_radius_m)?;
        check(
            matches!(self.rod_m.len(), 0 | 2) && self.rod_m.iter().flatten().all(|x| x.is_finite()),
            "rod_m",
            "[] or two finite points (mount, far end); the count given is",
            self.rod_m.len() as f64,
        )?;
        check(
            matches!(self.lidar_mount.len(), 0 | 6)
                && self.lidar_mount.iter().all(|x| x.is_finite()),
            "lidar_mount",
            "[] or six finite numbers (x, y, z, roll, pitch, yaw); the count given is",
            self.lidar_mount.len() as f64,
        )?;
        check(positive(self.stale_after_s), "stale_after_s", "positive", self.stale_after_s)
    }

    /// The configured LiDAR mount in B, if one is given.
    pub fn lidar_mount(&self) -> Option<Isometry3<f64>> {
        match *self.lidar_mount.as_slice() {
            [x, y, z, roll, pitch, yaw] => Some(Isometry3::from_parts(
                Translation3::new(x, y, z),
                UnitQuaternion::from_euler_angles(roll, pitch, yaw),
            )),
            _ => None,
        }
    }

    /// The rod's segment in B, if one is configured.
    pub fn rod(&self) -> Option<Segment> {
        match self.rod_m.as_slice() {
            [start, end] => {
                Some(Segment { start: Vector3::from(*start), end: Vector3::from(*end) })
            }
            _ => None,
        }
    }
}

fn check(
    ok: bool,
    field: &'static str,
    rule: &'static str,
    value: f64,
) -> Result<(), InvalidCbfParam> {
    if ok { Ok(()) } else { Err(InvalidCbfParam { field, rule, value }) }
}

/// The barrier and its Lie derivatives at one state (Eq. H and lyapunov_values).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Barrier {
    /// H(y) [m].
    pub h: f64,
    /// L_fH = −v_b [m/s].
    pub lf_h: f64,
    /// L_gH = −T_h − v_b / a_max [s].
    pub lg_h: f64,
    /// Γ = L_fH + αH, the constraint at a_b = 0 [m/s].
    pub gamma: f64,
}

impl Barrier {
    /// The barrier at distance `distance_m` = −r_b from the obstacle, approaching at `v_b`.
    pub fn new(params: &CbfParams, a_max: f64, distance_m: f64, v_b: f64) -> Self {
        let h = distance_m - params.margin_m - params.horizon_s * v_b - 0.5 * v_b * v_b / a_max;
        let lf_h = -v_b;
        let lg_h = -params.horizon_s - v_b / a_max;
        Self { h, lf_h, lg_h, gamma: lf_h + params.alpha * h }
    }

    /// The correction a_b* along ô for a nominal acceleration `nominal_along` = a_nom·ô, by the
    /// module doc's rules (the paper's closed form at Γ' = Γ + L_gH a_nom·ô). Never positive.
    pub fn correction(&self, nominal_along: f64, max_acceleration: f64) -> f64 {
        let gamma = self.gamma + self.lg_h * nominal_along;
        if gamma >= 0.0 {
            0.0
        } else if self.lg_h < 0.0 {
            -gamma / self.lg_h
        } else {
            // Receding fast: only pushing away is safe (module doc).
            (-max_acceleration - nominal_along).min(0.0)
        }
    }
}

/// The nearest point of the last cloud that mattered.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle {
    /// The point in the world [m].
    pub position_world: Vector3<f64>,
    /// ô when it was seen (world, horizontal, unit): the direction used should the base come to
    /// stand exactly under or over the point.
    pub direction_world: Vector2<f64>,
    /// Time of the cloud it came from [s].
    pub time_s: f64,
}

/// What one cloud held, for logs and tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CloudStats {
    /// Points inside the crop box (non-finite points never are).
    pub in_crop: usize,
    /// Points of the crop the self filter dropped (trunk, rod and hand).
    pub self_filtered: usize,
}

/// The CBF's output for one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CbfOutput {
    /// a_nom + a_b* ô, before the caller's clamp (world, horizontal) [m/s²].
    pub acceleration: Vector2<f64>,
    /// a_b* [m/s²]; never positive.
    pub correction: f64,
    /// H [m]; `f64::MAX` without an obstacle.
    pub h: f64,
    /// The paper's Γ = L_fH + αH, at a_b = 0 and without the nominal [m/s]; `f64::MAX` without
    /// an obstacle.
    pub gamma: f64,
    /// Horizontal distance from the base to the obstacle, −r_b [m]; `f64::MAX` without one.
    pub distance_m: f64,
    /// ô (world, horizontal, unit); zero without an obstacle.
    pub direction: Vector2<f64>,
    /// Whether the correction is not zero.
    pub active: bool,
    /// Whether the last cloud is older than `stale_after_s`, or none came yet.
    pub stale: bool,
    /// Whether an obstacle constrains the motion.
    pub obstacle: bool,
}

impl Default for CbfOutput {
    /// No obstacle, nothing seen yet.
    fn default() -> Self {
        Self {
            acceleration: Vector2::zeros(),
            correction: 0.0,
            h: f64::MAX,
            gamma: f64::MAX,
            distance_m: f64::MAX,
            direction: Vector2::zeros(),
            active: false,
            stale: true,
            obstacle: false,
        }
    }
}

/// Points per [`CoarseCrop::mask`]: one bit each in a `u64`.
const CHUNK: usize = 64;

/// How much the coarse crop widens the box [m]: far more than its f32 rounding, which is about
/// 1e-7 of the LiDAR-frame coordinates, themselves within the crop's reach plus the mount
/// offset for any point the exact test keeps (a rotation preserves lengths).
const COARSE_SLACK_M: f32 = 1e-3;

/// The crop box, slightly widened, tested in f32 without branching: the crop rejects nearly all
/// of a cloud in no order a branch predictor could learn, so the rejection must not branch.
/// The points it keeps go through the exact f64 test; being wider, it never loses one of them.
#[derive(Debug, Clone, Copy)]
struct CoarseCrop {
    rotation: [[f32; 3]; 3],
    translation: [f32; 3],
    low: [f32; 3],
    high: [f32; 3],
}

impl CoarseCrop {
    fn new(lidar_in_base: &Isometry3<f64>, crop: &CropBox) -> Self {
        let r = lidar_in_base.rotation.to_rotation_matrix().into_inner();
        let t = lidar_in_base.translation.vector;
        let low = [crop.x_min_m, -crop.half_width_m, crop.z_min_m];
        let high = [crop.x_max_m, crop.half_width_m, crop.z_max_m];
        Self {
            rotation: std::array::from_fn(|i| std::array::from_fn(|j| r[(i, j)] as f32)),
            translation: std::array::from_fn(|i| t[i] as f32),
            low: low.map(|v| v as f32 - COARSE_SLACK_M),
            high: high.map(|v| v as f32 + COARSE_SLACK_M),
        }
    }

    /// Bit i set when `chunk[i]` may be in the crop (at most [`CHUNK`] points). A non-finite
    /// coordinate makes every B coordinate NaN or infinite, which fail the bounds: such points
    /// are never candidates.
    fn mask(&self, chunk: &[[f32; 3]]) -> u64 {
        let (r, t) = (&self.rotation, &self.translation);
        // Flags first, in a loop the compiler vectorises; the bits after, from the flags.
        let mut flags = [0u8; CHUNK];
        for (flag, q) in flags.iter_mut().zip(chunk) {
            let mut inside = true;
            for k in 0..3 {
                let b = r[k][0] * q[0] + r[k][1] * q[1] + r[k][2] * q[2] + t[k];
                // `&`, not `&&`: no branch.
                inside &= (b >= self.low[k]) & (b <= self.high[k]);
            }
            *flag = u8::from(inside);
        }
        let mut mask = 0;
        for (word, bytes) in flags.chunks_exact(8).enumerate() {
            let bytes = u64::from_le_bytes(bytes.try_into().expect("chunks of 8"));
            // Byte j of `bytes` is 0 or 1; the product lands byte j's bit at bit 56 + j, with no
            // two bytes meeting and no carry into the top byte (tested for all 256 patterns).
            mask |= (bytes.wrapping_mul(0x0102_0408_1020_4080) >> 56) << (8 * word);
        }
        mask
    }
}

/// The rod (or any segment) with the radius around it, prepared for many point tests.
#[derive(Debug, Clone, Copy)]
struct Capsule {
    start: Vector3<f64>,
    axis: Vector3<f64>,
    /// 1 / ‖axis‖², or 0 for a degenerate segment (a ball around `start`).
    inverse_length_squared: f64,
    radius_squared: f64,
}

impl Capsule {
    fn new(segment: &Segment, radius: f64) -> Self {
        let axis = segment.end - segment.start;
        let length_squared = axis.norm_squared();
        Self {
            start: segment.start,
            axis,
            inverse_length_squared: if length_squared > 0.0 { 1.0 / length_squared } else { 0.0 },
            radius_squared: radius * radius,
        }
    }

    fn distance_squared(&self, p: &Vector3<f64>) -> f64 {
        let from_start = p - self.start;
        let t = (from_start.dot(&self.axis) * self.inverse_length_squared).clamp(0.0, 1.0);
        (from_start - self.axis * t).norm_squared()
    }

    fn contains(&self, p: &Vector3<f64>) -> bool {
        self.distance_squared(p) <= self.radius_squared
    }
}

/// The collision-avoidance filter: the obstacle from the clouds, the barrier at each tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Cbf {
    params: CbfParams,
    max_acceleration: f64,
    obstacle: Option<Obstacle>,
    last_cloud_s: Option<f64>,
}

impl Cbf {
    /// A filter that has seen no cloud yet (no obstacle, stale), braking at most at
    /// `max_acceleration` (a_max, also the caller's clamp) [m/s²].
    pub fn new(params: CbfParams, max_acceleration: f64) -> Result<Self, InvalidCbfParam> {
        params.validate()?;
        check(positive(max_acceleration), "max_acceleration", "positive", max_acceleration)?;
        Ok(Self { params, max_acceleration, obstacle: None, last_cloud_s: None })
    }

    /// The parameters.
    pub fn params(&self) -> &CbfParams {
        &self.params
    }

    /// The obstacle that stands, if any.
    pub fn obstacle(&self) -> Option<&Obstacle> {
        self.obstacle.as_ref()
    }

    /// Time of the last cloud taken [s].
    pub fn last_cloud_s(&self) -> Option<f64> {
        self.last_cloud_s
    }

    /// Takes a cloud stamped `time_s`, `points` in the LiDAR frame, with the LiDAR's pose in B,
    /// B's pose in the world and the rod's axis in B while one is attached (module doc). A
    /// cloud with a non-finite stamp, or older than the last one taken, is ignored (`None`):
    /// it must not replace newer data. Allocates nothing.
    pub fn observe(
        &mut self,
        time_s: f64,
        points: &[[f32; 3]],
        lidar_in_base: &Isometry3<f64>,
        base_in_world: &Isometry3<f64>,
        body: &SelfShape,
        rod: Option<Segment>,
    ) -> Option<CloudStats> {
        if !time_s.is_finite() || self.last_cloud_s.is_some_and(|last| time_s < last) {
            return None;
        }
        let p = &self.params;
        let crop = &p.crop_m;
        let rod = rod.map(|segment| Capsule::new(&segment, p.rod_radius_m));
        let r = lidar_in_base.rotation.to_rotation_matrix().into_inner();
        let t = lidar_in_base.translation.vector;
        let coarse = CoarseCrop::new(lidar_in_base, crop);
        // Only the horizontal rows of B's orientation: the distance that ranks points is the
        // one the barrier uses, the world's horizontal one.
        let world = base_in_world.rotation.to_rotation_matrix().into_inner();
        let horizontal = world.fixed_rows::<2>(0);
        let mut stats = CloudStats::default();
        let mut nearest: Option<(f64, Vector3<f64>, Vector2<f64>)> = None;
        for chunk in points.chunks(CHUNK) {
            let mut candidates = coarse.mask(chunk);
            while candidates != 0 {
                let q = &chunk[candidates.trailing_zeros() as usize];
                candidates &= candidates - 1;
                // The exact test, in f64, on the few points the coarse one let through.
                let q = Vector3::new(f64::from(q[0]), f64::from(q[1]), f64::from(q[2]));
                let in_base = r * q + t;
                if !crop.contains(&in_base) {
                    continue;
                }
                stats.in_crop += 1;
                if body.contains(&in_base) || rod.is_some_and(|rod| rod.contains(&in_base)) {
                    stats.self_filtered += 1;
                    continue;
                }
                let offset = horizontal * in_base;
                let distance_squared = offset.norm_squared();
                if nearest.is_none_or(|(best, _, _)| distance_squared < best) {
                    nearest = Some((distance_squared, in_base, offset));
                }
            }
        }
        self.last_cloud_s = Some(time_s);
        self.obstacle = nearest.map(|(distance_squared, in_base, offset)| {
            let direction = if distance_squared.sqrt() > MIN_DISTANCE_M {
                offset / distance_squared.sqrt()
            } else {
                // Right under or over the base (only with an extreme tilt): take the heading.
                let heading = world.fixed_view::<2, 1>(0, 0).into_owned();
                if heading.norm() > MIN_DISTANCE_M { heading.normalize() } else { Vector2::x() }
            };
            Obstacle {
                position_world: (base_in_world * Point3::from(in_base)).coords,
                direction_world: direction,
                time_s,
            }
        });
        Some(stats)
    }

    /// Whether, at `time_s`, the last cloud is older than `stale_after_s` (or none came).
    pub fn is_stale(&self, time_s: f64) -> bool {
        // Written so that a NaN time is stale too.
        !self.last_cloud_s.is_some_and(|last| time_s - last <= self.params.stale_after_s)
    }

    /// Filters the nominal acceleration (world, horizontal) at `time_s` for the base at
    /// `base_position_xy_world` moving at `base_velocity_xy_world` (module doc). Inputs are
    /// expected finite; a non-finite one yields a non-finite acceleration for the caller's guard.
    /// Allocates nothing.
    pub fn filter(
        &self,
        time_s: f64,
        base_position_xy_world: Vector2<f64>,
        base_velocity_xy_world: Vector2<f64>,
        nominal_acceleration_world: Vector2<f64>,
    ) -> CbfOutput {
        let stale = self.is_stale(time_s);
        let Some(obstacle) = &self.obstacle else {
            return CbfOutput {
                acceleration: nominal_acceleration_world,
                stale,
                ..CbfOutput::default()
            };
        };
        let offset = obstacle.position_world.xy() - base_position_xy_world;
        let distance_m = offset.norm();
        let direction = if distance_m > MIN_DISTANCE_M {
            offset / distance_m
        } else {
            obstacle.direction_world
        };
        let v_b = base_velocity_xy_world.dot(&direction);
        let barrier = Barrier::new(&self.params, self.max_acceleration, distance_m, v_b);
        let correction =
            barrier.correction(nominal_acceleration_world.dot(&direction), self.max_acceleration);
        CbfOutput {
            acceleration: nominal_acceleration_world + direction * correction,
            correction,
            h: barrier.h,
            gamma: barrier.gamma,
            distance_m,
            direction,
            active: correction != 0.0,
            stale,
            obstacle: true,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Quaternion, Translation3, UnitQuaternion};
    use proptest::prelude::*;

    /// The follower's configured CBF (the file's figures).
    fn params() -> CbfParams {
        CbfParams::default()
    }

    /// a_max [m/s²].
    const A_MAX: f64 = 1.0;

    const NONE: Option<Segment> = None;

    fn cbf() -> Cbf {
        Cbf::new(params(), A_MAX).expect("the defaults are valid")
    }

    /// The Go2's body at its stand pose, as the follower's self filter sees it.
    fn body() -> SelfShape {
        let model = crate::model::RobotModel::go2();
        let mut body =
            SelfShape::new(&model, &crate::model::PayloadParams::default(), params().self_margin_m);
        let stand = crate::Vector12::from_fn(|i, _| [0.0, 0.9, -1.8][i % 3]);
        body.pose(&crate::Quadruped::go2(), &stand);
        body
    }

    /// B's pose in the world: standing at (x, y), 0.3 m high, heading `yaw`.
    fn pose(x: f64, y: f64, yaw: f64) -> Isometry3<f64> {
        Isometry3::new(Vector3::new(x, y, 0.3), Vector3::z() * yaw)
    }

    /// A filter that saw `points` (given in B: the LiDAR at B's origin) from `base` at t = 0.
    fn seeing(points: &[[f32; 3]], base: &Isometry3<f64>, rod: Option<Segment>) -> Cbf {
        let mut cbf = cbf();
        cbf.observe(0.0, points, &Isometry3::identity(), base, &body(), rod).expect("first cloud");
        cbf
    }

    fn xy(p: &Isometry3<f64>) -> Vector2<f64> {
        p.translation.vector.xy()
    }

    /// The paper's Γ (its last equation, written out) and L_gH, for the defaults.
    fn paper_gamma_and_lg_h(distance: f64, v_b: f64) -> (f64, f64) {
        let (alpha, t_h, delta, a_max) = (500.0, 0.5, 0.3, 1.0);
        let r_b = -distance;
        let gamma = -v_b + alpha * (-r_b - delta - t_h * v_b - 0.5 * v_b * v_b / a_max);
        (gamma, -t_h - v_b / a_max)
    }

    #[test]
    fn the_barrier_matches_values_worked_by_hand() {
        let p = params();
        // At rest exactly δ = 0.3 m away: H = 0.3 − 0.3 − 0 − 0 = 0, on the boundary.
        let b = Barrier::new(&p, A_MAX, 0.3, 0.0);
        assert_eq!((b.h, b.lf_h, b.lg_h, b.gamma), (0.0, 0.0, -0.5, 0.0));
        // Approaching at 1 m/s from 1.3 m: H = 1.3 − 0.3 − 0.5·1 − ½·1²/1 = 0: 0.5 m coasting for
        // T_h and 0.5 m braking at 1 m/s² end exactly at the margin.
        assert!(Barrier::new(&p, A_MAX, 1.3, 1.0).h.abs() < 1e-15);
        assert!(Barrier::new(&p, A_MAX, 1.3 + 1e-9, 1.0).h > 0.0);
        assert!(Barrier::new(&p, A_MAX, 1.3 - 1e-9, 1.0).h < 0.0);
        // 0.6 m, approaching at 0.5 m/s: H = 0.6 − 0.3 − 0.25 − 0.125 = −0.075, L_fH = −0.5,
        // L_gH = −0.5 − 0.5 = −1, Γ = −0.5 + 500·(−0.075) = −38, so a_b* = −Γ/L_gH = −38.
        let b = Barrier::new(&p, A_MAX, 0.6, 0.5);
        assert!((b.h + 0.075).abs() < 1e-15 && b.lf_h == -0.5 && b.lg_h == -1.0);
        assert!((b.gamma + 38.0).abs() < 1e-12);
        assert!((b.correction(0.0, 1.0) + 38.0).abs() < 1e-12);
    }

    #[test]
    fn a_follower_closing_in_on_a_leader_ahead_is_pushed_away() {
        let base = pose(1.0, -2.0, 0.7);
        let cbf = seeing(&[[0.6, 0.0, 0.0]], &base, NONE);
        let heading = Vector2::new(0.7f64.cos(), 0.7f64.sin());
        let out = cbf.filter(0.05, xy(&base), heading * 0.5, Vector2::zeros());
        assert!(out.obstacle && out.active && !out.stale);
        // ô points from the base to the leader, along the heading; r_b = −0.6 (behind it).
        assert!((out.direction - heading).norm() < 1e-7, "{}", out.direction);
        assert!((out.distance_m - 0.6).abs() < 1e-7);
        // The hand values of the test above: H = −0.075 < 0, a_b* = −38, away from the leader.
        assert!((out.h + 0.075).abs() < 1e-6 && out.correction < 0.0);
        assert!((out.acceleration - heading * out.correction).norm() < 1e-12);
        assert!(out.acceleration.dot(&heading) < 0.0);
    }

    #[test]
    fn a_slow_follower_far_behind_is_left_alone() {
        let mut params = params();
        params.crop_m.x_max_m = 6.0;
        let mut cbf = Cbf::new(params, A_MAX).unwrap();
        let base = pose(0.0, 0.0, 0.0);
        cbf.observe(0.0, &[[5.0, 0.0, 0.0]], &Isometry3::identity(), &base, &body(), NONE).unwrap();
        let nominal = Vector2::new(0.4, -0.2);
        let out = cbf.filter(0.0, xy(&base), Vector2::new(0.1, 0.0), nominal);
        // H = 5 − 0.3 − 0.5·0.1 − ½·0.01 = 4.645 > 0, and Γ' = −0.1 + 500 H − 0.6·0.4 > 0.
        assert!(out.obstacle && !out.active && out.correction == 0.0);
        assert!((out.h - 4.645).abs() < 1e-12);
        assert_eq!(out.acceleration, nominal);
    }

    #[test]
    fn an_empty_crop_is_no_constraint() {
        let base = pose(0.0, 0.0, 0.0);
        // Behind, above, below, beside and beyond the crop.
        let outside =
            [[-0.5, 0.0, 0.0], [1.0, 0.0, 0.8], [1.0, 0.0, -0.4], [1.0, 0.7, 0.0], [2.5, 0.0, 0.0]];
        for cloud in [&outside[..], &[]] {
            let mut cbf = cbf();
            let stats =
                cbf.observe(0.0, cloud, &Isometry3::identity(), &base, &body(), NONE).unwrap();
            assert_eq!(stats, CloudStats::default());
            let nominal = Vector2::new(0.3, 0.1);
            let out = cbf.filter(0.01, xy(&base), Vector2::new(2.0, 0.0), nominal);
            assert!(!out.obstacle && !out.active && !out.stale && cbf.obstacle().is_none());
            assert_eq!(out.acceleration, nominal);
            assert!(out.h == f64::MAX && out.gamma == f64::MAX && out.distance_m == f64::MAX);
        }
    }

    #[test]
    fn no_cloud_yet_is_stale_and_unconstrained() {
        let out = cbf().filter(0.0, Vector2::zeros(), Vector2::zeros(), Vector2::x());
        assert!(out.stale && !out.obstacle && out.acceleration == Vector2::x());
    }

    #[test]
    fn a_stale_cloud_keeps_the_obstacle_and_a_fresh_empty_one_clears_it() {
        let base = pose(0.0, 0.0, 0.0);
        let mut cbf = seeing(&[[0.5, 0.2, 0.0]], &base, NONE);
        let v = Vector2::new(0.5, 0.0);
        let fresh = cbf.filter(0.5, xy(&base), v, Vector2::zeros());
        assert!(fresh.obstacle && !fresh.stale);
        let stale = cbf.filter(3.0, xy(&base), v, Vector2::zeros());
        assert!(stale.obstacle && stale.stale && stale.active);
        assert_eq!(stale.acceleration, fresh.acceleration);
        cbf.observe(3.1, &[], &Isometry3::identity(), &base, &body(), NONE).unwrap();
        let cleared = cbf.filter(3.2, xy(&base), v, Vector2::zeros());
        assert!(!cleared.obstacle && !cleared.stale && !cleared.active);
    }

    #[test]
    fn older_or_unstamped_clouds_are_ignored() {
        let base = pose(0.0, 0.0, 0.0);
        let mut cbf = cbf();
        cbf.observe(1.0, &[[0.5, 0.3, 0.0]], &Isometry3::identity(), &base, &body(), NONE).unwrap();
        let kept = *cbf.obstacle().unwrap();
        assert!(cbf.observe(0.9, &[], &Isometry3::identity(), &base, &body(), NONE).is_none());
        assert!(cbf.observe(f64::NAN, &[], &Isometry3::identity(), &base, &body(), NONE).is_none());
        assert_eq!(cbf.obstacle(), Some(&kept));
        assert_eq!(cbf.last_cloud_s(), Some(1.0));
    }

    #[test]
    fn the_obstacle_stays_put_in_the_world_while_the_robot_moves() {
        let yaw = 0.5f64;
        let heading = Vector2::new(yaw.cos(), yaw.sin());
        let base = pose(1.0, 2.0, yaw);
        let cbf = seeing(&[[1.0, 0.0, 0.1]], &base, NONE);
        let o = cbf.obstacle().unwrap();
        let expected = Vector2::new(1.0, 2.0) + heading;
        assert!((o.position_world.xy() - expected).norm() < 1e-12);
        assert!((o.position_world.z - 0.4).abs() < 1e-7);
        // Having walked 0.3 m towards it, the base is 0.7 m away; sideways, ô turns.
        let ahead = cbf.filter(0.0, xy(&base) + heading * 0.3, Vector2::zeros(), Vector2::zeros());
        assert!((ahead.distance_m - 0.7).abs() < 1e-12);
        let side = Vector2::new(-heading.y, heading.x);
        let aside = cbf.filter(0.0, xy(&base) + side, Vector2::zeros(), Vector2::zeros());
        assert!((aside.distance_m - 2f64.sqrt()).abs() < 1e-12);
        assert!((aside.direction - (heading - side) / 2f64.sqrt()).norm() < 1e-12);
    }

    #[test]
    fn standing_right_over_the_point_keeps_the_direction_it_was_seen_in() {
        let base = pose(0.0, 0.0, 0.0);
        let cbf = seeing(&[[0.8, 0.0, 0.0]], &base, NONE);
        let over = Vector2::new(0.8, 0.0);
        let out = cbf.filter(0.0, over, Vector2::zeros(), Vector2::zeros());
        assert_eq!(out.direction, Vector2::x());
        assert!(out.distance_m < 1e-7 && out.h < 0.0 && out.correction < 0.0);
    }

    #[test]
    fn non_finite_points_are_skipped() {
        let (nan, inf) = (f32::NAN, f32::INFINITY);
        let cloud = [[nan, 0.0, 0.0], [0.3, inf, 0.0], [-inf, 0.0, 0.0], [1.0, 0.1, 0.0]];
        let mut cbf = cbf();
        let lidar = Isometry3::new(Vector3::new(0.2, 0.0, 0.1), Vector3::new(0.0, 0.05, 0.1));
        let stats = cbf.observe(0.0, &cloud, &lidar, &pose(0.0, 0.0, 0.0), &body(), NONE).unwrap();
        assert_eq!(stats.in_crop, 1);
        let expected = lidar * Point3::new(1.0, 0.1, 0.0);
        let o = cbf.obstacle().unwrap().position_world;
        assert!((o - expected.coords - Vector3::new(0.0, 0.0, 0.3)).norm() < 1e-7);
    }

    #[test]
    fn a_point_from_the_pitched_go2_lidar_lands_where_expected() {
        // The Go2's L1 LiDAR mount (go2.xml's `lidar` site), built as given.
        let rotation: UnitQuaternion<f64> =
            UnitQuaternion::from_quaternion(Quaternion::new(0.1313159683, 0.0, 0.9913405653, 0.0));
        let lidar = Isometry3::from_parts(Translation3::new(0.28945, 0.0, -0.046825), rotation);
        // It is the URDF's pitch of 2.8782 rad about y (rpy (0, 2.8782, 0)).
        assert!((rotation.angle() - 2.8782).abs() < 1e-4);
        let (w, qy) = (rotation.w, rotation.j);
        // A unit quaternion (w, 0, y, 0) rotates (x, ·, z) by
        // [[1 − 2y², 2wy], [−2wy, 1 − 2y²]] and leaves y alone.
        let (c, s) = (1.0 - 2.0 * qy * qy, 2.0 * w * qy);
        let q = [-1.0f32, 0.25, 0.25];
        let (qx, qz) = (f64::from(q[0]), f64::from(q[2]));
        let in_base = Vector3::new(c * qx + s * qz + 0.28945, 0.25, -s * qx + c * qz - 0.046825);
        // Backwards and up in the LiDAR frame is ahead of the trunk, inside the crop.
        assert!(params().crop_m.contains(&in_base), "{in_base}");
        let base = pose(0.0, 0.0, 0.0);
        let mut cbf = cbf();
        let stats = cbf.observe(0.0, &[q], &lidar, &base, &body(), NONE).unwrap();
        assert_eq!(stats, CloudStats { in_crop: 1, self_filtered: 0 });
        let o = cbf.obstacle().unwrap().position_world;
        assert!((o - (in_base + Vector3::new(0.0, 0.0, 0.3))).norm() < 1e-12, "{o}");
    }

    /// A rod from its mount on the trunk to a hand 0.8 m ahead, within the crop throughout.
    fn rod() -> Segment {
        Segment { start: Vector3::new(0.2, 0.0, 0.09), end: Vector3::new(0.95, 0.06, 0.3) }
    }

    /// Points on the rod's surface and inside it, its far end, a hand blob around the far end
    /// and a grid over the trunk box: all within reach of the self filter.
    fn rod_trunk_and_hand() -> Vec<[f32; 3]> {
        let rod = rod();
        let axis = rod.end - rod.start;
        let u = axis.cross(&Vector3::z()).normalize();
        let w = axis.cross(&u).normalize();
        let mut cloud = Vec::new();
        let push = |cloud: &mut Vec<[f32; 3]>, p: Vector3<f64>| {
            cloud.push([p.x as f32, p.y as f32, p.z as f32]);
        };
        for i in 0..=100 {
            let on_axis = rod.start + axis * (f64::from(i) / 100.0);
            for k in 0..12 {
                let angle = f64::from(k) * std::f64::consts::TAU / 12.0;
                let radial = u * angle.cos() + w * angle.sin();
                push(&mut cloud, on_axis + radial * 0.07);
                push(&mut cloud, on_axis + radial * 0.03);
            }
        }
        push(&mut cloud, rod.end);
        // The hand: a ball of 7 cm around the far end, beyond it too.
        for k in 0..200 {
            let k = f64::from(k);
            let (theta, phi) = (k * 2.399963, (1.0 - 2.0 * (k + 0.5) / 200.0).acos());
            let dir = Vector3::new(phi.sin() * theta.cos(), phi.sin() * theta.sin(), phi.cos());
            push(&mut cloud, rod.end + dir * (0.07 * (k % 7.0 + 1.0) / 7.0));
        }
        // The trunk's own box (the model's `trunk` geom) and the head's spheres' centres.
        let h = Vector3::new(0.1881, 0.04675, 0.057);
        push(&mut cloud, Vector3::new(0.293, 0.0, -0.06));
        push(&mut cloud, Vector3::new(0.285, 0.0, 0.01));
        for i in 0..=10 {
            for j in 0..=6 {
                for k in 0..=4 {
                    let f = |n: i32, steps: f64| f64::from(n) / steps * 2.0 - 1.0;
                    let p = Vector3::new(h.x * f(i, 10.0), h.y * f(j, 6.0), h.z * f(k, 4.0));
                    push(&mut cloud, p * 0.999);
                }
            }
        }
        cloud
    }

    #[test]
    fn the_rod_the_hand_and_the_trunk_never_trigger_the_cbf() {
        let base = pose(0.3, 0.1, -0.4);
        let cloud = rod_trunk_and_hand();
        let mut cbf = cbf();
        let stats =
            cbf.observe(0.0, &cloud, &Isometry3::identity(), &base, &body(), Some(rod())).unwrap();
        assert!(stats.in_crop > 1000 && stats.self_filtered == stats.in_crop, "{stats:?}");
        let out = cbf.filter(0.0, xy(&base), Vector2::new(0.5, 0.0), Vector2::zeros());
        assert!(!out.obstacle && !out.active);
        // Without the rod attached its points are an obstacle: the filter is what removes them.
        cbf.observe(0.1, &cloud, &Isometry3::identity(), &base, &body(), NONE).unwrap();
        assert!(cbf.obstacle().is_some());
    }

    #[test]
    fn with_the_rod_a_box_face_ahead_is_what_the_cbf_sees() {
        let base = pose(0.0, 0.0, 0.0);
        let mut cloud = rod_trunk_and_hand();
        for i in -6..=6 {
            for k in -4..=8 {
                cloud.push([0.8, i as f32 * 0.05, k as f32 * 0.05]);
            }
        }
        let mut cbf = cbf();
        let stats =
            cbf.observe(0.0, &cloud, &Isometry3::identity(), &base, &body(), Some(rod())).unwrap();
        assert!(stats.self_filtered < stats.in_crop);
        let o = cbf.obstacle().unwrap().position_world;
        // The face's nearest points are those at y = 0, 0.8 m ahead.
        assert!((o.x - 0.8).abs() < 1e-7 && o.y == 0.0, "{o}");
        let out = cbf.filter(0.0, xy(&base), Vector2::zeros(), Vector2::zeros());
        assert!((out.distance_m - 0.8).abs() < 1e-7 && out.direction == Vector2::x());
    }

    #[test]
    fn the_coarse_mask_has_bit_i_set_exactly_for_point_i_inside() {
        let coarse = CoarseCrop::new(&Isometry3::identity(), &params().crop_m);
        let (inside, outside) = ([1.0f32, 0.0, 0.0], [-1.0f32, 0.0, 0.0]);
        for word in 0..8 {
            for pattern in 0u64..256 {
                let chunk: [[f32; 3]; CHUNK] = std::array::from_fn(|i| {
                    let set = i / 8 == word && pattern >> (i % 8) & 1 == 1;
                    if set { inside } else { outside }
                });
                assert_eq!(coarse.mask(&chunk), pattern << (8 * word));
            }
        }
        // A short last chunk: the missing points are not candidates.
        assert_eq!(coarse.mask(&[inside, outside, inside]), 0b101);
    }

    #[test]
    fn segment_distance_is_to_the_nearest_point_of_the_segment() {
        let s = Segment { start: Vector3::zeros(), end: Vector3::new(2.0, 0.0, 0.0) };
        assert_eq!(s.distance_squared(&Vector3::new(1.0, 3.0, 4.0)), 25.0);
        assert_eq!(s.distance_squared(&Vector3::new(-3.0, 4.0, 0.0)), 25.0);
        assert_eq!(s.distance_squared(&Vector3::new(5.0, 0.0, 4.0)), 25.0);
        let point = Segment { start: Vector3::x(), end: Vector3::x() };
        assert_eq!(point.distance_squared(&Vector3::new(1.0, 0.0, 2.0)), 4.0);
    }

    #[test]
    fn validate_names_the_bad_field() {
        assert_eq!(params().validate(), Ok(()));
        type Spoil = fn(&mut CbfParams);
        let cases: [(&str, Spoil); 11] = [
            ("alpha", |p| p.alpha = 0.0),
            ("horizon_s", |p| p.horizon_s = f64::NAN),
            ("margin_m", |p| p.margin_m = -0.1),
            ("crop.x_max_m", |p| p.crop_m.x_max_m = 0.05),
            ("crop.half_width_m", |p| p.crop_m.half_width_m = 0.0),
            ("crop.z_min_m", |p| p.crop_m.z_min_m = f64::NEG_INFINITY),
            ("crop.z_max_m", |p| p.crop_m.z_max_m = -0.3),
            ("self_margin_m", |p| p.self_margin_m = -0.1),
            ("rod_m", |p| p.rod_m = vec![[0.0; 3]]),
            ("rod_radius_m", |p| p.rod_radius_m = f64::INFINITY),
            ("stale_after_s", |p| p.stale_after_s = 0.0),
        ];
        for (field, spoil) in cases {
            let mut p = params();
            spoil(&mut p);
            let err = p.validate().unwrap_err();
            assert_eq!(err.field, field, "{err}");
            assert!(err.to_string().starts_with(&format!("cbf.{field} must be ")), "{err}");
            assert!(Cbf::new(p, A_MAX).is_err());
        }
        let err = Cbf::new(params(), -1.0).unwrap_err();
        assert_eq!(err.field, "max_acceleration", "{err}");
    }

    /// A point somewhere in the default crop and beyond the body's reach (the head ends 0.34 m
    /// ahead, and the margin is 3 cm).
    fn ahead() -> impl Strategy<Value = [f32; 3]> {
        (0.4f32..2.0, -0.6f32..0.6, -0.25f32..0.5).prop_map(|(x, y, z)| [x, y, z])
    }

    fn base_pose() -> impl Strategy<Value = Isometry3<f64>> {
        (-5.0..5.0f64, -5.0..5.0f64, -3.2..3.2f64).prop_map(|(x, y, yaw)| pose(x, y, yaw))
    }

    fn vector(limit: f64) -> impl Strategy<Value = Vector2<f64>> {
        (-limit..limit, -limit..limit).prop_map(|(x, y)| Vector2::new(x, y))
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 512, failure_persistence: None, ..ProptestConfig::default() })]

        #[test]
        fn the_filtered_acceleration_satisfies_the_barrier_constraint(
            point in ahead(),
            base in base_pose(),
            velocity in vector(1.5),
            nominal in vector(3.0),
        ) {
            let p = params();
            let cbf = seeing(&[point], &base, NONE);
            let out = cbf.filter(0.0, xy(&base), velocity, nominal);
            prop_assert!(out.obstacle && out.correction <= 0.0);
            // H from the geometry, independently of the module's bookkeeping.
            let seen = base * Point3::new(f64::from(point[0]), f64::from(point[1]), f64::from(point[2]));
            let distance = (seen.coords.xy() - xy(&base)).norm();
            let v_b = velocity.dot(&out.direction);
            let h = distance - p.margin_m - p.horizon_s * v_b - 0.5 * v_b * v_b / A_MAX;
            prop_assert!((out.h - h).abs() < 1e-9, "{} vs {h}", out.h);
            let (lf_h, lg_h) = (-v_b, -p.horizon_s - v_b / A_MAX);
            let constraint = |a: Vector2<f64>| lf_h + lg_h * a.dot(&out.direction) + p.alpha * out.h;
            if lg_h < 0.0 {
                prop_assert!(constraint(out.acceleration) >= -1e-9, "{}", constraint(out.acceleration));
                if constraint(nominal) >= 0.0 {
                    // Γ' ≥ 0: the nominal passes untouched.
                    prop_assert!(!out.active && out.acceleration == nominal);
                } else {
                    // The least correction: the constraint holds with equality.
                    prop_assert!(out.active && constraint(out.acceleration).abs() < 1e-9);
                }
            }
        }

        #[test]
        fn with_a_zero_nominal_the_correction_is_the_papers_closed_form(
            point in ahead(),
            base in base_pose(),
            velocity in vector(1.5),
        ) {
            let cbf = seeing(&[point], &base, NONE);
            let out = cbf.filter(0.0, xy(&base), velocity, Vector2::zeros());
            let (gamma, lg_h) = paper_gamma_and_lg_h(out.distance_m, velocity.dot(&out.direction));
            prop_assert!((out.gamma - gamma).abs() < 1e-9);
            if lg_h < 0.0 {
                let paper = if gamma >= 0.0 { 0.0 } else { -gamma / lg_h };
                prop_assert!((out.correction - paper).abs() <= 1e-12 * (1.0 + paper.abs()));
                prop_assert!((out.acceleration - out.direction * paper).norm() <= 1e-12 * (1.0 + paper.abs()));
                if gamma >= 0.0 {
                    prop_assert!(out.acceleration == Vector2::zeros() && !out.active);
                }
            }
        }

        #[test]
        fn receding_fast_it_only_ever_pushes_away(
            offset in (0.0..3.0f64, -3.2..3.2f64),
            speed in 0.5..3.0f64,
            lateral in -1.0..1.0f64,
            nominal in vector(3.0),
        ) {
            // The obstacle at the world origin, the base `offset` away, receding at `speed` ≥
            // a_max T_h along ô (so L_gH ≥ 0) with some lateral motion.
            let cbf = seeing(&[[1.0, 0.0, 0.0]], &pose(-1.0, 0.0, 0.0), NONE);
            let (distance, bearing) = offset;
            let o = Vector2::new(bearing.cos(), bearing.sin());
            let across = Vector2::new(-o.y, o.x);
            let position = -o * distance;
            let velocity = -o * speed + across * lateral;
            let out = cbf.filter(0.0, position, velocity, nominal);
            prop_assume!(out.distance_m > 1e-6);
            prop_assert!((out.direction - o).norm() < 1e-9);
            let p = params();
            let lg_h = -p.horizon_s + speed / A_MAX;
            prop_assert!(lg_h >= 0.0 && out.correction <= 0.0);
            let along = out.acceleration.dot(&o);
            // L_fH = −v_b = speed.
            let gamma_nominal = speed + p.alpha * out.h + lg_h * nominal.dot(&o);
            if gamma_nominal >= 0.0 {
                prop_assert!(out.acceleration == nominal);
            } else {
                prop_assert!((along - nominal.dot(&o).min(-A_MAX)).abs() < 1e-12);
            }
            // Never towards the leader unless the nominal itself is, and constraint-free.
            prop_assert!(along <= nominal.dot(&o) + 1e-12);
        }

        #[test]
        fn h_is_the_margin_left_after_coasting_for_t_h_and_braking_at_a_max(
            distance in 0.0..3.0f64,
            v in 0.0..2.0f64,
        ) {
            // Simulate the stop: T_h at speed v, then −a_max until at rest, in exact steps.
            let p = params();
            let dt: f64 = 1e-4;
            let (mut travelled, mut speed, mut t) = (0.0, v, 0.0);
            while speed > 0.0 {
                let a = if t < p.horizon_s { 0.0 } else { -A_MAX };
                let step = if a < 0.0 { dt.min(speed / A_MAX) } else { dt.min(p.horizon_s - t).max(1e-15) };
                travelled += speed * step + 0.5 * a * step * step;
                speed += a * step;
                t += step;
            }
            let left = distance - travelled - p.margin_m;
            let h = Barrier::new(&p, A_MAX, distance, v).h;
            prop_assert!((h - left).abs() < 1e-9, "{h} vs {left}");
        }

        #[test]
        fn the_coarse_crop_never_loses_a_point_of_the_exact_one(
            near_faces in prop::collection::vec((0usize..6, -0.02..0.02f64, (0.0..1.0f64, 0.0..1.0f64)), 1..200),
        ) {
            // Points within 2 cm of the crop's faces (in B), seen by the pitched Go2 LiDAR.
            let p = params();
            let c = p.crop_m;
            let lidar = Isometry3::from_parts(
                Translation3::new(0.28945, 0.0, -0.046825),
                UnitQuaternion::from_quaternion(Quaternion::new(0.1313159683, 0.0, 0.9913405653, 0.0)),
            );
            let span = |lo: f64, hi: f64, u: f64| lo + (hi - lo) * u;
            let cloud: Vec<[f32; 3]> = near_faces.iter().map(|&(face, off, (u, v))| {
                let (x, y, z) = (span(c.x_min_m, c.x_max_m, u), span(-c.half_width_m, c.half_width_m, v), span(c.z_min_m, c.z_max_m, v));
                let b = match face {
                    0 => Vector3::new(c.x_min_m + off, y, z),
                    1 => Vector3::new(c.x_max_m + off, y, z),
                    2 => Vector3::new(x, -c.half_width_m + off, z),
                    3 => Vector3::new(x, c.half_width_m + off, z),
                    4 => Vector3::new(x, y, c.z_min_m + off),
                    _ => Vector3::new(x, y, c.z_max_m + off),
                };
                let q = lidar.inverse() * Point3::from(b);
                [q.x as f32, q.y as f32, q.z as f32]
            }).collect();
            let exact = cloud.iter().filter(|q| {
                let b = lidar * Point3::new(f64::from(q[0]), f64::from(q[1]), f64::from(q[2]));
                c.contains(&b.coords)
            }).count();
            let mut cbf = cbf();
            let stats = cbf.observe(0.0, &cloud, &lidar, &pose(0.0, 0.0, 0.0), &body(), NONE).unwrap();
            prop_assert_eq!(stats.in_crop, exact);
        }

        #[test]
        fn the_obstacle_is_the_nearest_point_the_filters_keep(
            cloud in prop::collection::vec((-0.5f32..2.5, -1.0f32..1.0, -0.5f32..0.8).prop_map(|(x, y, z)| [x, y, z]), 0..60),
            yaw in -3.2..3.2f64,
            attached in any::<bool>(),
        ) {
            let p = params();
            let base = pose(0.5, -0.5, yaw);
            let rod = attached.then(rod);
            let cbf = seeing(&cloud, &base, rod);
            // Brute force with the public geometry: yaw alone leaves B's xy distances as they are.
            let kept = cloud.iter().map(|q| Vector3::new(f64::from(q[0]), f64::from(q[1]), f64::from(q[2]))).filter(|q| {
                let on_trunk = body().contains(q);
                let on_rod = rod.is_some_and(|r| r.distance_squared(q) <= p.rod_radius_m * p.rod_radius_m);
                p.crop_m.contains(q) && !on_trunk && !on_rod
            });
            let nearest = kept.map(|q| q.xy().norm()).fold(None, |best: Option<f64>, d| Some(best.map_or(d, |b| b.min(d))));
            let out = cbf.filter(0.0, xy(&base), Vector2::zeros(), Vector2::zeros());
            match nearest {
                None => prop_assert!(!out.obstacle),
                Some(d) => prop_assert!(out.obstacle && (out.distance_m - d).abs() < 1e-12, "{} vs {d}", out.distance_m),
            }
        }
    }
}
