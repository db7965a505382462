//! Names and units of states, inputs, parameters and outputs.

use serde::{Deserialize, Serialize};

/// The name and unit of one signal (a state, input, parameter or output component).
///
/// Names are used in logs, CSV headers (`name [unit]`), error messages and plot labels.
/// Units are SI strings such as `m`, `m/s`, `T`, `1/m`; an empty unit means dimensionless.
///
/// # Example
/// ```
/// use steer_framework::Signal;
/// let s = Signal::new("px", "m");
/// assert_eq!(s.header(), "px [m]");
/// assert_eq!(Signal::new("hx", "").header(), "hx");
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub struct Signal {
    /// Short identifier, e.g. `px`.
    pub name: &'static str,
    /// SI unit, e.g. `m`; empty for dimensionless.
    pub unit: &'static str,
}

impl Signal {
    /// A signal with a name and a unit.
    ///
    /// # Example
    /// ```
    /// # use steer_framework::Signal;
    /// assert_eq!(Signal::new("v", "m/s").unit, "m/s");
    /// ```
    pub const fn new(name: &'static str, unit: &'static str) -> Self {
        Self { name, unit }
    }

    /// The CSV column header: `name [unit]`, or `name` when dimensionless.
    ///
    /// # Example
    /// ```
    /// # use steer_framework::Signal;
    /// assert_eq!(Signal::new("B", "T").header(), "B [T]");
    /// ```
    pub fn header(&self) -> String {
        if self.unit.is_empty() {
            self.name.to_string()
        } else {
            format!("{} [{}]", self.name, self.unit)
        }
    }
}

/// An owned column description read back from a file header (`name [unit]`).
///
/// # Example
/// ```
/// use steer_framework::signal::Column;
/// let c = Column::parse("px [m]");
/// assert_eq!((c.name.as_str(), c.unit.as_str()), ("px", "m"));
/// assert_eq!(Column::parse("hx").unit, "");
/// ```
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Column {
    /// Column name.
    pub name: String,
    /// Column unit; empty when none is given.
    pub unit: String,
}

impl Column {
    /// Parses `name [unit]` or `name`.
    ///
    /// # Example
    /// ```
    /// # use steer_framework::signal::Column;
    /// assert_eq!(Column::parse(" t [s] ").name, "t");
    /// ```
    pub fn parse(header: &str) -> Self {
        let h = header.trim();
        if let (Some(open), true) = (h.rfind('['), h.ends_with(']')) {
            Self {
                name: h[..open].trim().to_string(),
                unit: h[open + 1..h.len() - 1].trim().to_string(),
            }
        } else {
            Self {
                name: h.to_string(),
                unit: String::new(),
            }
        }
    }

    /// Formats back to `name [unit]`.
    ///
    /// # Example
    /// ```
    /// # use steer_framework::signal::Column;
    /// assert_eq!(Column::parse("v [m/s]").header(), "v [m/s]");
    /// ```
    pub fn header(&self) -> String {
        if self.unit.is_empty() {
            self.name.clone()
        } else {
            format!("{} [{}]", self.name, self.unit)
        }
    }
}

impl From<Signal> for Column {
    fn from(s: Signal) -> Self {
        Self {
            name: s.name.to_string(),
            unit: s.unit.to_string(),
        }
    }
}
