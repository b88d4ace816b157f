//! Changing a scenario file's keys from outside it: `tandem-scenarios run --set KEY=VALUE`, and
//! each trial of a sweep (its drawn parameters are such assignments).
//!
//! A key is a dotted path through the file's tables, with `[i]` to pick the i-th of an array
//! of tables, as the file's own names say: `physics.friction`, `robot[0].yaw_rad`,
//! `force[1].at_s`, `robot[0].payload[0].mass_kg`, `robot[0].controller.config.gait.period_s`.
//! A value is TOML (`0.5`, `[1.0, 0.0]`, `"trot"`). Tables on the way are created when
//! missing, so a follower's `config` can gain a key; whether the key means anything is then
//! the scenario parser's verdict, which names it.

use std::fmt;

/// One assignment, `KEY=VALUE`.
#[derive(Debug, Clone, PartialEq)]
pub struct Assignment {
    /// The dotted key.
    pub key: String,
    /// The value.
    pub value: toml::Value,
}

/// Why an assignment cannot be made.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {problem}")]
pub struct OverrideError {
    /// The key as given.
    pub key: String,
    /// What is wrong.
    pub problem: String,
}

impl fmt::Display for Assignment {
    /// `KEY=VALUE`, the value written as TOML: parsing it back gives the same assignment (a
    /// float is written in the shortest form that reads back to the same bits).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}={}", self.key, self.value)
    }
}

impl std::str::FromStr for Assignment {
    type Err = OverrideError;

    /// Parses `KEY=VALUE`; a value that is not TOML is an error naming the key.
    fn from_str(text: &str) -> Result<Self, OverrideError> {
        let error = |key: &str, problem: String| OverrideError { key: key.to_string(), problem };
        let Some((key, value)) = text.split_once('=') else {
            return Err(error(text, "expected KEY=VALUE".to_string()));
        };
        let key = key.trim();
        path(key)?;
        let value = parse_value(value.trim())
            .map_err(|e| error(key, format!("'{}' is not a TOML value: {e}", value.trim())))?;
        Ok(Assignment { key: key.to_string(), value })
    }
}

/// A TOML value on its own (`0.5`, `[1, 2]`, `"trot"`, `{ a = 1 }`).
fn parse_value(text: &str) -> Result<toml::Value, String> {
    let mut table: toml::Table =
        toml::from_str(&format!("v = {text}")).map_err(|e| e.message().to_string())?;
    table.remove("v").ok_or_else(|| "no value".to_string())
}

/// One step of a key: a table's key, then an index into the array it holds.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Step<'a> {
    name: &'a str,
    index: Option<usize>,
}

fn path(key: &str) -> Result<Vec<Step<'_>>, OverrideError> {
    let error = |problem: &str| OverrideError { key: key.to_string(), problem: problem.into() };
    key.split('.')
        .map(|part| {
            let (name, index) = match part.split_once('[') {
                None => (part, None),
                Some((name, rest)) => {
                    let index = rest
                        .strip_suffix(']')
                        .and_then(|i| i.parse::<usize>().ok())
                        .ok_or_else(|| error("expected NAME[INDEX] with a number in brackets"))?;
                    (name, Some(index))
                }
            };
            let valid = !name.is_empty()
                && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
            if !valid {
                return Err(error("expected names of letters, digits, _ and -, joined by '.'"));
            }
            Ok(Step { name, index })
        })
        .collect()
}

/// Sets `assignment.key` in `table` to its value.
pub fn apply(table: &mut toml::Table, assignment: &Assignment) -> Result<(), OverrideError> {
    let key = assignment.key.as_str();
    let steps = path(key)?;
    let error = |at: &str, problem: String| OverrideError {
        key: key.to_string(),
        problem: format!("at '{at}': {problem}"),
    };
    let mut here = table;
    let last = steps.len() - 1;
    for (k, step) in steps.iter().enumerate() {
        let slot = match step.index {
            None if k == last => {
                here.insert(step.name.to_string(), assignment.value.clone());
                return Ok(());
            }
            None => here.entry(step.name).or_insert_with(|| toml::Value::Table(toml::Table::new())),
            Some(i) => {
                let Some(toml::Value::Array(items)) = here.get_mut(step.name) else {
                    return Err(error(step.name, "the file has no array here".to_string()));
                };
                let len = items.len();
                let item = items
                    .get_mut(i)
                    .ok_or_else(|| error(step.name, format!("index {i} of {len} entries")))?;
                if k == last {
                    *item = assignment.value.clone();
                    return Ok(());
                }
                item
            }
        };
        here = match slot {
            toml::Value::Table(t) => t,
            other => {
                return Err(error(step.name, format!("a {} is not a table", other.type_str())));
            }
        };
    }
    unreachable!("the last step returns")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(text: &str) -> toml::Table {
        toml::from_str(text).unwrap()
    }

    fn set(t: &mut toml::Table, text: &str) -> Result<(), OverrideError> {
        apply(t, &text.parse()?)
    }

    #[test]
    fn keys_reach_tables_arrays_of_tables_and_new_config_tables() {
        let mut t = table(
            "duration_s = 5.0\n[physics]\nfriction = 0.8\n\
             [[robot]]\nname = \"a\"\ncontroller = { kind = \"follower\" }\n\
             [[robot.payload]]\nmass_kg = 1.0\n",
        );
        set(&mut t, "physics.friction=0.45").unwrap();
        set(&mut t, "robot[0].payload[0].mass_kg = 7.5").unwrap();
        set(&mut t, "robot[0].controller.config.gait.period_s=0.28").unwrap();
        set(&mut t, "latency.histogram=[0.9, 0.1]").unwrap();
        let expected = table(
            "duration_s = 5.0\n[physics]\nfriction = 0.45\n\
             [[robot]]\nname = \"a\"\n\
             controller = { kind = \"follower\", config = { gait = { period_s = 0.28 } } }\n\
             [[robot.payload]]\nmass_kg = 7.5\n[latency]\nhistogram = [0.9, 0.1]\n",
        );
        assert_eq!(t, expected);
    }

    #[test]
    fn a_bad_key_or_value_is_named() {
        let mut t = table("[[robot]]\nname = \"a\"\n[physics]\nfriction = 0.8\n");
        for (text, wanted) in [
            ("robot[3].name=\"b\"", "index 3 of 1 entries"),
            ("physics[0]=1", "no array here"),
            ("physics.friction.x=1", "a float is not a table"),
            ("physics.friction=abc", "is not a TOML value"),
            ("physics..friction=1", "expected names"),
            ("robot[x].name=1", "number in brackets"),
            ("friction", "expected KEY=VALUE"),
        ] {
            let e = set(&mut t, text).unwrap_err();
            assert!(e.to_string().contains(wanted), "{text}: {e}");
        }
    }

    #[test]
    fn an_assignment_prints_as_it_parses() {
        for value in [0.1 + 0.2, -1.0e-7, 123456.789, std::f64::consts::PI, 2.0] {
            let a = Assignment { key: "physics.friction".into(), value: toml::Value::Float(value) };
            let back: Assignment = a.to_string().parse().unwrap();
            assert_eq!(back, a, "{a}");
        }
        let a: Assignment = "latency.histogram=[0.8, 0.2]".parse().unwrap();
        assert_eq!(a.to_string().parse::<Assignment>().unwrap(), a);
        let s: Assignment = "gait.mode=\"trot\"".parse().unwrap();
        assert_eq!(s.to_string(), "gait.mode=\"trot\"");
    }
}
