//! Choices known by name: the scenario, model and trajectory names that the CLI's options, the
//! Python keywords and the JSON reports share, each with the one line of help the CLI lists.

/// A choice among a fixed set, known by a short name.
///
/// # Example
/// ```
/// use steer_apps::Named;
/// use steer_apps::needle::TrackTrajectory;
/// assert_eq!(TrackTrajectory::from_name("S-Turn")?, TrackTrajectory::STurn);
/// assert_eq!(TrackTrajectory::ALL.len(), 6);
/// assert!(TrackTrajectory::from_name("square").unwrap_err().to_string().contains("cube, circle"));
/// # Ok::<(), steer_apps::UnknownName>(())
/// ```
pub trait Named: Copy + Sized + 'static {
    /// What is chosen (`trajectory`, `model`): the subject of the error for an unknown name.
    const WHAT: &'static str;
    /// Every choice, in the order the CLI lists them.
    const ALL: &'static [Self];
    /// The short name (the CLI value, the Python keyword value, the JSON string).
    fn name(self) -> &'static str;
    /// One line on what the choice is (the CLI's help lists it).
    fn description(self) -> &'static str;
    /// The choice with this name, compared without regard to ASCII case.
    ///
    /// # Errors
    /// [`UnknownName`] listing the names there are.
    fn from_name(name: &str) -> Result<Self, UnknownName> {
        Self::ALL
            .iter()
            .copied()
            .find(|c| c.name().eq_ignore_ascii_case(name))
            .ok_or_else(|| UnknownName {
                what: Self::WHAT,
                given: name.to_string(),
                names: Self::ALL.iter().map(|c| c.name()).collect(),
            })
    }
}

/// A name that is none of the choices.
///
/// # Example
/// ```
/// use steer_apps::Named;
/// let e = steer_apps::thesis::NeedleModelKind::from_name("kite").unwrap_err();
/// assert_eq!(e.to_string(), "unknown model `kite`: one of mnm, binm");
/// assert_eq!(e.names, ["mnm", "binm"]);
/// ```
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown {what} `{given}`: one of {}", .names.join(", "))]
pub struct UnknownName {
    /// What was chosen (`trajectory`, `model`).
    pub what: &'static str,
    /// The name given.
    pub given: String,
    /// The names there are.
    pub names: Vec<&'static str>,
}

/// `Display` and `FromStr` for a [`Named`] type, through its name.
macro_rules! named_text {
    ($t:ty) => {
        impl std::fmt::Display for $t {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str($crate::Named::name(*self))
            }
        }
        impl std::str::FromStr for $t {
            type Err = $crate::UnknownName;
            fn from_str(s: &str) -> Result<Self, Self::Err> {
                <$t as $crate::Named>::from_name(s)
            }
        }
    };
}
pub(crate) use named_text;
