//! Cost of the CBF (paper Section II-F): processing one LiDAR cloud of 20,000 points (crop,
//! self filter, nearest point) and one tick of the barrier filter (criterion medians).
//!
//! `cargo bench -p tandem-follower --bench cbf`
//!
//! The cloud is uniform in a 4 m cube around the LiDAR, as the Go2 mounts it, with the rod
//! attached; about 3 % of it falls in the default crop box. A reference loop doing one dot
//! product per point of the same cloud gives the machine's speed, to read the others against on
//! a loaded machine.

#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector2, Vector3};
use std::hint::black_box;
use tandem_follower::compliance::cbf::{Cbf, Segment};

/// SplitMix64 (Steele, Lea and Flood, OOPSLA 2014): a seeded, dependency-free generator.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [−half, half): the top 24 bits make every f32 step equally likely.
    fn symmetric(&mut self, half: f32) -> f32 {
        ((self.next_u64() >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0) * half
    }
}

fn cbf(c: &mut Criterion) {
    let mut rng = SplitMix64(0x7a4d_e3c1);
    let cloud: Vec<[f32; 3]> =
        (0..20_000).map(|_| [rng.symmetric(2.0), rng.symmetric(2.0), rng.symmetric(2.0)]).collect();
    let lidar = Isometry3::from_parts(
        Translation3::new(0.28945, 0.0, -0.046825),
        UnitQuaternion::from_quaternion(Quaternion::new(0.1313159683, 0.0, 0.9913405653, 0.0)),
    );
    let base = Isometry3::new(Vector3::new(1.0, 2.0, 0.3), Vector3::z() * 0.4);
    let rod = Segment { start: Vector3::new(0.2, 0.0, 0.1), end: Vector3::new(0.9, 0.0, 0.3) };
    let params = tandem_follower::compliance::cbf::CbfParams::default();
    let mut body = tandem_follower::compliance::self_shape::SelfShape::new(
        &tandem_follower::model::RobotModel::go2(),
        &tandem_follower::model::PayloadParams::default(),
        params.self_margin_m,
    );
    let stand = tandem_follower::Vector12::from_fn(|i, _| [0.0, 0.9, -1.8][i % 3]);
    body.pose(&tandem_follower::Quadruped::go2(), &stand);
    let mut filter = Cbf::new(params, 1.0).expect("the defaults are valid");
    let stats = filter.observe(0.0, &cloud, &lidar, &base, &body, Some(rod)).expect("first cloud");
    println!(
        "cloud of {}: {} in the crop, {} of them self-filtered, obstacle {:?}",
        cloud.len(),
        stats.in_crop,
        stats.self_filtered,
        filter.obstacle().map(|o| o.position_world)
    );
    let mut t = 0.0;
    c.bench_function("cbf observe (20,000 points, rod attached)", |b| {
        b.iter(|| {
            t += 0.1;
            filter.observe(t, black_box(&cloud), &lidar, &base, &body, Some(rod))
        })
    });
    c.bench_function("reference: one dot product per point (machine speed)", |b| {
        b.iter(|| {
            let mut n = 0usize;
            for q in black_box(&cloud) {
                let x = 0.3 * f64::from(q[0]) + 0.2 * f64::from(q[1]) + 0.1 * f64::from(q[2]);
                n += usize::from(x > 0.5);
            }
            n
        })
    });
    let position = Vector2::new(1.0, 2.0);
    c.bench_function("cbf filter (one tick)", |b| {
        b.iter(|| {
            filter.filter(
                t,
                black_box(position),
                black_box(Vector2::new(0.6, 0.2)),
                black_box(Vector2::new(0.3, 0.0)),
            )
        })
    });
}

criterion_group!(benches, cbf);
criterion_main!(benches);
