//! The CBF's cloud processing (its self filter posed included) and its per-tick filter allocate nothing (docs/conventions.md,
//! Real-time rules): a counting global allocator watches this thread while they run.

use nalgebra::{Isometry3, Vector2, Vector3};
use tandem_follower::compliance::cbf::{Cbf, Segment};
use tandem_follower::compliance::self_shape::SelfShape;

#[path = "support/counting_allocator.rs"]
mod counting_allocator;
use counting_allocator::allocations_in;

#[test]
fn observe_and_filter_do_not_allocate() {
    // Points on a line through the crop, the trunk and the rod, plus one non-finite point: every
    // branch of the per-point loop is taken.
    let mut cloud: Vec<[f32; 3]> = (0..500).map(|i| [i as f32 * 0.01 - 1.0, 0.05, 0.1]).collect();
    cloud.push([f32::NAN, 0.0, 0.0]);
    let rod = Segment { start: Vector3::new(0.2, 0.0, 0.1), end: Vector3::new(0.9, 0.0, 0.3) };
    let lidar = Isometry3::new(Vector3::new(0.28945, 0.0, -0.046825), Vector3::y() * 2.8782);
    let base = Isometry3::new(Vector3::new(1.0, 2.0, 0.3), Vector3::z() * 0.4);
    let params = tandem_follower::compliance::cbf::CbfParams::default();
    let margin = params.self_margin_m;
    let mut cbf = Cbf::new(params, 1.0).expect("the defaults are valid");
    let model = tandem_follower::model::RobotModel::go2();
    let quadruped = tandem_follower::Quadruped::go2();
    let mut body =
        SelfShape::new(&model, &tandem_follower::model::PayloadParams::default(), margin);
    let stand = tandem_follower::Vector12::from_fn(|i, _| [0.0, 0.9, -1.8][i % 3]);
    // The counter itself works: a Vec allocates.
    assert!(allocations_in(|| drop(std::hint::black_box(vec![1u8; 16]))) > 0);
    let count = allocations_in(|| {
        for k in 0..10 {
            let t = f64::from(k) * 0.1;
            body.pose(&quadruped, std::hint::black_box(&stand));
            let stats =
                cbf.observe(t, std::hint::black_box(&cloud), &lidar, &base, &body, Some(rod));
            let out = cbf.filter(
                t + 0.05,
                std::hint::black_box(Vector2::new(1.0, 2.0)),
                Vector2::new(0.5, 0.1),
                Vector2::new(0.2, 0.0),
            );
            std::hint::black_box((stats, out));
        }
    });
    assert!(cbf.obstacle().is_some(), "the cloud holds an obstacle");
    assert_eq!(count, 0, "allocations in SelfShape::pose, Cbf::observe and Cbf::filter");
}
