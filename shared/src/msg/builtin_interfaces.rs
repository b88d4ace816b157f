//! `builtin_interfaces`: ROS 2's time stamp and duration.

use super::{Definition, Message};
use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// `builtin_interfaces/msg/Time`: a point in time as seconds and nanoseconds since the clock's
/// epoch (ROS 2 design article "Clock and Time"). In tandem, the epoch of the clock that stamped
/// the message.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Time {
    /// Whole seconds; negative before the epoch.
    pub sec: i32,
    /// Nanoseconds added to `sec`, in `0..1_000_000_000`.
    pub nanosec: u32,
}

impl Time {
    const NANOS_PER_SEC: i64 = 1_000_000_000;

    /// The time `nanos` nanoseconds after the epoch. As `rclcpp::Time` does, negative times round
    /// the seconds down so that `nanosec` stays in `0..1e9` (−1 ns is `sec = −1`,
    /// `nanosec = 999_999_999`). Times beyond `i32` seconds (about ±68 years) saturate to the
    /// first or last representable nanosecond.
    pub fn from_nanos(nanos: i64) -> Self {
        let sec = nanos.div_euclid(Self::NANOS_PER_SEC);
        // rem_euclid of a positive divisor is in 0..1e9, which fits in u32.
        let nanosec = nanos.rem_euclid(Self::NANOS_PER_SEC) as u32;
        match i32::try_from(sec) {
            Ok(sec) => Self { sec, nanosec },
            Err(_) if sec < 0 => Self { sec: i32::MIN, nanosec: 0 },
            Err(_) => Self { sec: i32::MAX, nanosec: 999_999_999 },
        }
    }

    /// Nanoseconds since the epoch (exact: every `Time` fits in an `i64` of nanoseconds).
    pub fn to_nanos(self) -> i64 {
        i64::from(self.sec) * Self::NANOS_PER_SEC + i64::from(self.nanosec)
    }

    /// The time `seconds` after the epoch, rounded to the nanosecond (saturating as
    /// [`Time::from_nanos`]; NaN is the epoch).
    pub fn from_seconds(seconds: f64) -> Self {
        Self::from_nanos((seconds * 1e9).round() as i64)
    }

    /// Seconds since the epoch.
    pub fn to_seconds(self) -> f64 {
        self.to_nanos() as f64 * 1e-9
    }
}

impl Message for Time {
    const TYPE: &'static str = "builtin_interfaces/msg/Time";
    const DEFINITION: &'static str = "int32 sec\nuint32 nanosec\n";
    const FIELD_TYPES: &'static [Definition] = &[];

    fn write(&self, w: &mut CdrWriter) {
        w.write(self.sec);
        w.write(self.nanosec);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { sec: r.read()?, nanosec: r.read()? })
    }
}

/// `builtin_interfaces/msg/Duration`: a span of time as seconds and nanoseconds, e.g. how long a
/// [`crate::msg::visualization_msgs::Marker`] stays shown. As for [`Time`], ROS 2 keeps `nanosec`
/// in `0..1_000_000_000` and makes a negative duration's `sec` negative.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Duration {
    /// Whole seconds; negative for a negative duration.
    pub sec: i32,
    /// Nanoseconds added to `sec`, in `0..1_000_000_000`.
    pub nanosec: u32,
}

impl Message for Duration {
    const TYPE: &'static str = "builtin_interfaces/msg/Duration";
    const DEFINITION: &'static str = "int32 sec\nuint32 nanosec\n";
    const FIELD_TYPES: &'static [Definition] = &[];

    fn write(&self, w: &mut CdrWriter) {
        w.write(self.sec);
        w.write(self.nanosec);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { sec: r.read()?, nanosec: r.read()? })
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn seconds_round_to_the_nanosecond_and_back() {
        let t = super::Time::from_seconds(12.345_678_901_4);
        assert_eq!((t.sec, t.nanosec), (12, 345_678_901));
        assert!((t.to_seconds() - 12.345_678_901).abs() < 1e-12);
        let before = super::Time::from_seconds(-0.25);
        assert_eq!((before.sec, before.nanosec), (-1, 750_000_000));
        assert_eq!(before.to_seconds(), -0.25);
    }

    use super::*;

    #[test]
    fn from_nanos_keeps_nanosec_in_range() {
        assert_eq!(Time::from_nanos(0), Time { sec: 0, nanosec: 0 });
        assert_eq!(Time::from_nanos(1_500_000_000), Time { sec: 1, nanosec: 500_000_000 });
        assert_eq!(Time::from_nanos(-1), Time { sec: -1, nanosec: 999_999_999 });
        assert_eq!(Time::from_nanos(-1_000_000_000), Time { sec: -1, nanosec: 0 });
        for nanos in [0, 1, -1, 123_456_789_012, -123_456_789_012] {
            assert_eq!(Time::from_nanos(nanos).to_nanos(), nanos);
        }
    }

    #[test]
    fn from_nanos_saturates_outside_i32_seconds() {
        assert_eq!(Time::from_nanos(i64::MAX), Time { sec: i32::MAX, nanosec: 999_999_999 });
        assert_eq!(Time::from_nanos(i64::MIN), Time { sec: i32::MIN, nanosec: 0 });
    }
}
