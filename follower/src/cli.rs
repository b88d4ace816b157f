//! Command-line parsing helpers for the `tandem-follower` binary.

use tandem_shared::robot::JOINT_NAMES;

use crate::{Quadruped, Vector12};

/// Parses exactly `N` comma-separated finite numbers, e.g. `0,0.9,-1.8`.
pub fn parse_numbers<const N: usize>(text: &str) -> Result<[f64; N], String> {
    let items: Vec<&str> = text.split(',').map(str::trim).collect();
    if items.len() != N {
        return Err(format!("expected {N} comma-separated numbers, got {}", items.len()));
    }
    let mut out = [0.0; N];
    for (i, item) in items.iter().enumerate() {
        let value: f64 =
            item.parse().map_err(|_| format!("item {} ('{item}') is not a number", i + 1))?;
        if !value.is_finite() {
            return Err(format!("item {} is {item}: every value must be finite", i + 1));
        }
        out[i] = value;
    }
    Ok(out)
}

/// Checks joint angles against the model's position limits; the error names the joint.
pub fn check_joint_limits(quad: &Quadruped, joints: &Vector12) -> Result<(), String> {
    match quad.limit_violation(joints) {
        None => Ok(()),
        Some((i, q)) => {
            let l = quad.limits[i];
            Err(format!(
                "{} = {q} rad is outside its range [{}, {}]",
                JOINT_NAMES[i], l.lower, l.upper
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_parse_and_bad_ones_are_named() {
        assert_eq!(parse_numbers::<3>(" 1, -2.5,3e-1 "), Ok([1.0, -2.5, 0.3]));
        assert!(parse_numbers::<3>("1,2").unwrap_err().contains("expected 3"));
        assert!(parse_numbers::<3>("1,x,3").unwrap_err().contains("item 2 ('x')"));
        assert!(parse_numbers::<3>("1,2,NaN").unwrap_err().contains("finite"));
        assert!(parse_numbers::<2>("inf,1").unwrap_err().contains("item 1"));
    }

    #[test]
    fn limits_name_the_joint() {
        let quad = Quadruped::go2();
        let mut joints = Vector12::from_fn(|i, _| [0.0, 0.9, -1.8][i % 3]);
        assert!(check_joint_limits(&quad, &joints).is_ok());
        joints[5] = -0.5;
        let err = check_joint_limits(&quad, &joints).unwrap_err();
        assert!(err.starts_with("FR_calf_joint = -0.5"), "{err}");
    }
}
