//! The "another vehicle model" example (tests/examples/relaxation.rs) runs
//! and its gradients are right: adjoint and forward agree to round-off,
//! both match central differences, and vanishing relaxation lengths give
//! back the plain single-track model.

#[path = "../examples/relaxation.rs"]
mod relaxation;

#[test]
fn relaxation_model_gradients() {
    let r = relaxation::run().unwrap();
    assert_eq!(r.gradient.len(), 17);
    let largest = r.gradient.iter().map(|g| g.1.abs()).fold(0.0, f64::max);
    for (name, adjoint, forward, fd) in &r.gradient {
        assert!(
            (adjoint - forward).abs() <= 1e-10 * largest,
            "{name}: adjoint {adjoint} vs forward {forward}"
        );
        assert!(
            (adjoint - fd).abs() <= 1e-6 * largest,
            "{name}: adjoint {adjoint} vs central difference {fd}"
        );
    }
    // The lag matters mid-transient: longer relaxation, slower yaw build-up.
    let d = |n: &str| r.gradient.iter().find(|g| g.0 == n).unwrap().1;
    assert!(d("sigma_f") < 0.0);
    assert!((r.yaw_rate - r.unrelaxed_yaw_rate).abs() > 1e-3 * r.unrelaxed_yaw_rate);
    assert!(
        (r.nearly_unrelaxed_yaw_rate - r.unrelaxed_yaw_rate).abs() < 1e-3 * r.unrelaxed_yaw_rate,
        "{} vs {}",
        r.nearly_unrelaxed_yaw_rate,
        r.unrelaxed_yaw_rate
    );
}
