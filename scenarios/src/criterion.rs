//! Pass criteria of a scenario: `metric op threshold`, e.g. `base_height_mean_m >= 0.25`
//! (docs/conventions.md, Interface 2: `op` is one of `<`, `<=`, `>`, `>=`).

use std::fmt;
use std::str::FromStr;

/// A comparison operator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Op {
    /// `<`
    Less,
    /// `<=`
    LessOrEqual,
    /// `>`
    Greater,
    /// `>=`
    GreaterOrEqual,
}

impl Op {
    /// The operator's symbol.
    pub fn symbol(self) -> &'static str {
        match self {
            Op::Less => "<",
            Op::LessOrEqual => "<=",
            Op::Greater => ">",
            Op::GreaterOrEqual => ">=",
        }
    }
}

/// One pass criterion.
#[derive(Debug, Clone, PartialEq)]
pub struct PassCriterion {
    /// The metric's name.
    pub metric: String,
    /// The comparison.
    pub op: Op,
    /// The value compared against.
    pub threshold: f64,
}

/// Why a criterion did not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "'{text}' is not a criterion: {problem} (expected `metric op threshold`, op one of <, <=, >, >=)"
)]
pub struct CriterionError {
    /// The text given.
    pub text: String,
    /// What is wrong.
    pub problem: String,
}

impl PassCriterion {
    /// Whether a metric's value meets the criterion. A value that is not finite never does.
    pub fn holds(&self, value: f64) -> bool {
        value.is_finite()
            && match self.op {
                Op::Less => value < self.threshold,
                Op::LessOrEqual => value <= self.threshold,
                Op::Greater => value > self.threshold,
                Op::GreaterOrEqual => value >= self.threshold,
            }
    }
}

impl FromStr for PassCriterion {
    type Err = CriterionError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let fail =
            |problem: &str| CriterionError { text: text.to_string(), problem: problem.into() };
        let words: Vec<&str> = text.split_whitespace().collect();
        let [metric, op, threshold] = words[..] else {
            return Err(fail("it needs three words"));
        };
        let valid_name = metric
            .chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_' || c == '.');
        if !valid_name || metric.starts_with(['.', '_']) {
            return Err(fail("metric names are snake_case, optionally prefixed `robot.`"));
        }
        let op = match op {
            "<" => Op::Less,
            "<=" => Op::LessOrEqual,
            ">" => Op::Greater,
            ">=" => Op::GreaterOrEqual,
            _ => return Err(fail("unknown operator")),
        };
        let threshold: f64 =
            threshold.parse().map_err(|_| fail("the threshold is not a number"))?;
        if !threshold.is_finite() {
            return Err(fail("the threshold must be finite"));
        }
        Ok(Self { metric: metric.to_string(), op, threshold })
    }
}

impl fmt::Display for PassCriterion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} {} {}", self.metric, self.op.symbol(), self.threshold)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn criteria_parse_round_trip_and_hold() {
        let c: PassCriterion = "base_height_mean_m >= 0.25".parse().unwrap();
        assert_eq!(c.to_string(), "base_height_mean_m >= 0.25");
        assert!(c.holds(0.25) && c.holds(0.3) && !c.holds(0.2499));
        let strict: PassCriterion = "follower.rod_joint_gap_max_m < 1e-3".parse().unwrap();
        assert!(strict.holds(0.0009) && !strict.holds(0.001));
        for value in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert!(!strict.holds(value) && !c.holds(value));
        }
    }

    #[test]
    fn bad_criteria_say_why() {
        for (text, problem) in [
            ("height >= ", "three words"),
            ("height => 1", "unknown operator"),
            ("Height >= 1", "snake_case"),
            ("height >= abc", "not a number"),
            ("height >= inf", "finite"),
        ] {
            let err = text.parse::<PassCriterion>().unwrap_err();
            assert!(err.to_string().contains(problem), "{err}");
        }
    }
}
