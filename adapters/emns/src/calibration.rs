//! Reading multipole electromagnet model (MPEM) calibration files, the YAML format of ETH's
//! `mag_manip` / Tesla framework (docs/decisions/0012-emns-actuation.md).
//!
//! The YAML is parsed by `yaml-rust2` (pure Rust, YAML 1.2, maintained; `serde_yaml` is
//! archived). The reader walks the document itself, so that every refusal names the path of
//! the offending key (`Coil_2/Src_1/B_Coeff[0]`) and what is wrong; nothing is guessed.

use std::path::Path;

use nalgebra::Vector3;
use serde::Serialize;
use yaml_rust2::{Yaml, YamlLoader};

/// Why a calibration file was refused: the file, the key path and what is wrong.
///
/// # Example
/// ```
/// use steer_emns::Calibration;
/// let err = Calibration::from_yaml_str("Coil_List: [Coil_0]\n", "inline").unwrap_err();
/// assert!(err.to_string().contains("Coil_0"), "{err}");
/// ```
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: {path}: {what}")]
pub struct CalibrationError {
    /// The file (or the name given to a string).
    pub file: String,
    /// The key path inside the document (`/` between keys, `[k]` for list entries).
    pub path: String,
    /// What is wrong.
    pub what: String,
}

/// One source of a coil's field: a multipole expansion about `position` along `direction`.
///
/// # Example
/// ```
/// use steer_emns::Calibration;
/// let c = Calibration::from_yaml_str("
/// Coil_List: [Coil_0]
/// Coil_0:
///   Source_List: [Src_0]
///   Src_0: {A_Coeff: ~, B_Coeff: [1.0e-6, 2.0e-9], Source_Position: [0, 0, -0.1], Source_Direction: [0, 0, 1]}
/// ", "inline")?;
/// let s = &c.coils[0].sources[0];
/// assert_eq!((s.name.as_str(), s.position.z, s.direction.z), ("Src_0", -0.1, 1.0));
/// assert!(s.a.is_empty() && s.b == vec![1.0e-6, 2.0e-9]); // `~`: no interior terms
/// # Ok::<(), steer_emns::CalibrationError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Source {
    /// Name in the file.
    pub name: String,
    /// Position, m.
    pub position: Vector3<f64>,
    /// Unit axis (normalized on read).
    pub direction: Vector3<f64>,
    /// Interior coefficients `A_n`, n = 1, 2, … (empty for `~`).
    pub a: Vec<f64>,
    /// Exterior coefficients `B_n`, n = 1, 2, … (empty for `~`).
    pub b: Vec<f64>,
}

/// A coil (or the offset field): its sources; the field per ampere is their sum.
///
/// # Example
/// A coil of two sources; its field per ampere is their sum:
/// ```
/// use nalgebra::Vector3;
/// use steer_emns::{mpem::coil_field, Calibration};
/// let c = Calibration::from_yaml_str("
/// Coil_List: [Coil_0]
/// Coil_0:
///   Source_List: [Near, Far]
///   Near: {A_Coeff: ~, B_Coeff: [1.0e-6], Source_Position: [0, 0, -0.1], Source_Direction: [0, 0, 1]}
///   Far: {A_Coeff: ~, B_Coeff: [1.0e-6], Source_Position: [0, 0, 0.1], Source_Direction: [0, 0, 1]}
/// ", "inline")?;
/// let coil = &c.coils[0];
/// assert_eq!((coil.name.as_str(), coil.sources.len()), ("Coil_0", 2));
/// let p = Vector3::new(0.01, 0.0, 0.0);
/// let sum: Vector3<f64> = coil.sources.iter().map(|s| {
///     coil_field(&steer_emns::Coil { name: s.name.clone(), sources: vec![s.clone()] }, &p)
/// }).sum();
/// assert!((coil_field(coil, &p) - sum).norm() < 1e-18);
/// # Ok::<(), steer_emns::CalibrationError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Coil {
    /// Name in the file.
    pub name: String,
    /// Sources.
    pub sources: Vec<Source>,
}

/// The highest expansion order a calibration may have (published MPEM fits use 1–8; past
/// about 150 the terms overflow f64 and the field is NaN).
pub const MAX_ORDER: usize = 64;

/// An eMNS calibration: coils in current order, the optional zero-current offset field and the
/// calibrated workspace.
///
/// # Example
/// ```
/// use steer_emns::Calibration;
/// let text = "
/// System_Name: one_dipole
/// Workspace_Dimensions: [[-0.01, 0.01], [-0.01, 0.01], [-0.01, 0.01]]
/// Coil_List: [Coil_0]
/// Coil_0:
///   Source_List: [Src_0]
///   Src_0:
///     A_Coeff: ~
///     B_Coeff: [1.0e-6]
///     Source_Position: [0.0, 0.0, -0.1]
///     Source_Direction: [0.0, 0.0, 2.0]
/// ";
/// let c = Calibration::from_yaml_str(text, "inline")?;
/// assert_eq!(c.coils.len(), 1);
/// assert_eq!(c.coils[0].sources[0].direction.z, 1.0); // normalized, and the repair reported
/// assert!(c.repairs[0].contains("Coil_0/Src_0/Source_Direction"));
/// # Ok::<(), steer_emns::CalibrationError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Calibration {
    /// `System_Name` (empty when absent).
    pub system_name: String,
    /// The calibrated box `[[xmin, xmax], [ymin, ymax], [zmin, zmax]]`, m (`None` when absent).
    pub workspace: Option<[[f64; 2]; 3]>,
    /// Coils in the order of `Coil_List` (the order of the currents).
    pub coils: Vec<Coil>,
    /// The zero-current field, when the file has an `Offset` block.
    pub offset: Option<Coil>,
    /// What the reader repaired (directions normalized from lengths more than 1e-6 off one).
    pub repairs: Vec<String>,
}

/// A direction further than this from unit length is normalized *and reported* (files hold
/// directions up to ~1e-9 off unit length from rounding).
const DIRECTION_TOLERANCE: f64 = 1e-6;

struct Reader<'a> {
    file: &'a str,
    repairs: std::cell::RefCell<Vec<String>>,
}

impl Reader<'_> {
    fn fail(&self, path: &str, what: impl Into<String>) -> CalibrationError {
        CalibrationError {
            file: self.file.to_string(),
            path: path.to_string(),
            what: what.into(),
        }
    }

    fn get<'y>(&self, node: &'y Yaml, path: &str, key: &str) -> Result<&'y Yaml, CalibrationError> {
        match node {
            Yaml::Hash(h) => h
                .get(&Yaml::String(key.to_string()))
                .ok_or_else(|| self.fail(path, format!("missing key {key}"))),
            _ => Err(self.fail(path, "expected a mapping")),
        }
    }

    fn number(&self, node: &Yaml, path: &str) -> Result<f64, CalibrationError> {
        let v = match node {
            Yaml::Real(_) => node.as_f64(),
            Yaml::Integer(i) => Some(*i as f64),
            _ => None,
        }
        .ok_or_else(|| self.fail(path, format!("expected a number, got {}", describe(node))))?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.fail(path, format!("not finite: {v}")))
        }
    }

    /// A list of numbers written as a row (`[a, b]`), a column (`[[a], [b]]`) or block-style.
    fn numbers(&self, node: &Yaml, path: &str) -> Result<Vec<f64>, CalibrationError> {
        let Yaml::Array(items) = node else {
            return Err(self.fail(path, format!("expected a list, got {}", describe(node))));
        };
        items
            .iter()
            .enumerate()
            .map(|(k, item)| {
                let at = format!("{path}[{k}]");
                match item {
                    Yaml::Array(column) if column.len() == 1 => self.number(&column[0], &at),
                    Yaml::Array(column) => Err(self.fail(
                        &at,
                        format!("a column entry must hold one number, got {}", column.len()),
                    )),
                    other => self.number(other, &at),
                }
            })
            .collect()
    }

    fn vector(&self, node: &Yaml, path: &str) -> Result<Vector3<f64>, CalibrationError> {
        let v = self.numbers(node, path)?;
        if v.len() != 3 {
            return Err(self.fail(path, format!("expected 3 numbers, got {}", v.len())));
        }
        Ok(Vector3::new(v[0], v[1], v[2]))
    }

    /// Reads a list of expansion coefficients (see [`MAX_ORDER`]).
    fn coefficients(&self, node: &Yaml, path: &str) -> Result<Vec<f64>, CalibrationError> {
        match node {
            Yaml::Null => Ok(Vec::new()),
            Yaml::Array(_) => self.numbers(node, path),
            // a single number is an order-one coefficient
            Yaml::Real(_) | Yaml::Integer(_) => Ok(vec![self.number(node, path)?]),
            other => Err(self.fail(
                path,
                format!("expected a list of numbers or ~, got {}", describe(other)),
            )),
        }
    }

    fn names(&self, node: &Yaml, path: &str) -> Result<Vec<String>, CalibrationError> {
        let Yaml::Array(items) = node else {
            return Err(self.fail(
                path,
                format!("expected a list of names, got {}", describe(node)),
            ));
        };
        let mut out: Vec<String> = Vec::with_capacity(items.len());
        for (k, item) in items.iter().enumerate() {
            let name = item
                .as_str()
                .ok_or_else(|| self.fail(&format!("{path}[{k}]"), "expected a name"))?;
            if out.iter().any(|n| n == name) {
                return Err(self.fail(&format!("{path}[{k}]"), format!("{name} is listed twice")));
            }
            out.push(name.to_string());
        }
        if out.is_empty() {
            return Err(self.fail(path, "the list is empty"));
        }
        Ok(out)
    }

    fn source(&self, node: &Yaml, path: &str, name: &str) -> Result<Source, CalibrationError> {
        let a = self.coefficients(self.get(node, path, "A_Coeff")?, &format!("{path}/A_Coeff"))?;
        let b = self.coefficients(self.get(node, path, "B_Coeff")?, &format!("{path}/B_Coeff"))?;
        if a.is_empty() && b.is_empty() {
            return Err(self.fail(path, "both A_Coeff and B_Coeff are empty"));
        }
        for (key, c) in [("A_Coeff", &a), ("B_Coeff", &b)] {
            if c.len() > MAX_ORDER {
                return Err(self.fail(
                    &format!("{path}/{key}"),
                    format!(
                        "{} coefficients: at most {MAX_ORDER} (the order's Legendre terms overflow f64 long before order 400)",
                        c.len()
                    ),
                ));
            }
        }
        let position = self.vector(
            self.get(node, path, "Source_Position")?,
            &format!("{path}/Source_Position"),
        )?;
        let dir_path = format!("{path}/Source_Direction");
        let raw = self.vector(self.get(node, path, "Source_Direction")?, &dir_path)?;
        let n = raw.norm();
        if !(n.is_finite() && n > 1e-12) {
            return Err(self.fail(&dir_path, "the direction is the zero vector"));
        }
        if (n - 1.0).abs() > DIRECTION_TOLERANCE {
            self.repairs
                .borrow_mut()
                .push(format!("{dir_path}: length {n} normalized to 1"));
        }
        Ok(Source {
            name: name.to_string(),
            position,
            direction: raw / n,
            a,
            b,
        })
    }

    fn coil(&self, node: &Yaml, path: &str, name: &str) -> Result<Coil, CalibrationError> {
        let list_path = format!("{path}/Source_List");
        let names = self.names(self.get(node, path, "Source_List")?, &list_path)?;
        let mut sources = Vec::with_capacity(names.len());
        for s in &names {
            let at = format!("{path}/{s}");
            sources.push(self.source(self.get(node, path, s)?, &at, s)?);
        }
        Ok(Coil {
            name: name.to_string(),
            sources,
        })
    }
}

fn describe(node: &Yaml) -> String {
    match node {
        Yaml::Real(s) => format!("the number {s}"),
        Yaml::Integer(i) => format!("the integer {i}"),
        Yaml::String(s) => format!("the text {s:?}"),
        Yaml::Boolean(b) => format!("the boolean {b}"),
        Yaml::Array(a) => format!("a list of {}", a.len()),
        Yaml::Hash(_) => "a mapping".into(),
        Yaml::Null => "~ (null)".into(),
        _ => "an unsupported YAML node".into(),
    }
}

impl Calibration {
    /// Parses a calibration from YAML text; `origin` names it in errors.
    ///
    /// # Errors
    /// [`CalibrationError`] with the key path for invalid YAML, a missing or malformed key, a
    /// non-finite number, a zero direction, a source without coefficients, a duplicated name or
    /// an inverted workspace.
    pub fn from_yaml_str(text: &str, origin: &str) -> Result<Self, CalibrationError> {
        let r = Reader {
            file: origin,
            repairs: std::cell::RefCell::new(Vec::new()),
        };
        steer_framework::files::refuse_yaml_aliases(text).map_err(|(line, column)| {
            r.fail(
                &format!("line {line} column {column}"),
                "a YAML alias: aliases are refused (each can repeat a whole subtree, and nested ones grow without bound)",
            )
        })?;
        let docs = YamlLoader::load_from_str(text).map_err(|e| {
            r.fail(
                &format!("line {} column {}", e.marker().line(), e.marker().col() + 1),
                format!("invalid YAML: {}", e.info()),
            )
        })?;
        let [root] = docs.as_slice() else {
            return Err(r.fail(
                "",
                format!("expected one YAML document, got {}", docs.len()),
            ));
        };
        let system_name = match root {
            Yaml::Hash(h) => h
                .get(&Yaml::String("System_Name".into()))
                .and_then(Yaml::as_str)
                .unwrap_or_default()
                .to_string(),
            _ => return Err(r.fail("", "the document is not a mapping")),
        };
        let coil_names = r.names(r.get(root, "", "Coil_List")?, "Coil_List")?;
        let mut coils = Vec::with_capacity(coil_names.len());
        for name in &coil_names {
            coils.push(r.coil(r.get(root, "", name)?, name, name)?);
        }
        let offset = match root {
            Yaml::Hash(h) => match h.get(&Yaml::String("Offset".into())) {
                Some(node) => Some(r.coil(node, "Offset", "Offset")?),
                None => None,
            },
            _ => None,
        };
        let workspace = match root {
            Yaml::Hash(h) => match h.get(&Yaml::String("Workspace_Dimensions".into())) {
                Some(node) => Some(workspace(&r, node)?),
                None => None,
            },
            _ => None,
        };
        Ok(Self {
            system_name,
            workspace,
            coils,
            offset,
            repairs: r.repairs.into_inner(),
        })
    }

    /// Reads a calibration file.
    ///
    /// # Errors
    /// [`CalibrationError`] for an unreadable file or any refusal of [`Self::from_yaml_str`].
    ///
    /// # Example
    /// ```no_run
    /// let c = steer_emns::Calibration::load("octomag.yaml".as_ref())?;
    /// println!("{} coils", c.coils.len());
    /// # Ok::<(), steer_emns::CalibrationError>(())
    /// ```
    pub fn load(path: &Path) -> Result<Self, CalibrationError> {
        let origin = path.display().to_string();
        let text =
            steer_framework::files::read_capped(path, steer_framework::files::CONFIG_FILE_LIMIT)
                .map_err(|e| CalibrationError {
                    file: origin.clone(),
                    path: String::new(),
                    what: format!("cannot read: {e}"),
                })?;
        Self::from_yaml_str(&text, &origin)
    }

    /// Whether `p` (m) lies in the calibrated box (`true` when the file states none).
    ///
    /// # Example
    /// ```
    /// # let c = steer_emns::Calibration { system_name: String::new(),
    /// #     workspace: Some([[-0.01, 0.01]; 3]), coils: vec![], offset: None, repairs: vec![] };
    /// assert!(c.in_workspace(&nalgebra::Vector3::zeros()));
    /// assert!(!c.in_workspace(&nalgebra::Vector3::new(0.02, 0.0, 0.0)));
    /// ```
    pub fn in_workspace(&self, p: &Vector3<f64>) -> bool {
        self.workspace
            .is_none_or(|w| (0..3).all(|i| p[i] >= w[i][0] && p[i] <= w[i][1]))
    }
}

fn workspace(r: &Reader<'_>, node: &Yaml) -> Result<[[f64; 2]; 3], CalibrationError> {
    let path = "Workspace_Dimensions";
    let Yaml::Array(rows) = node else {
        return Err(r.fail(path, "expected [[xmin, xmax], [ymin, ymax], [zmin, zmax]]"));
    };
    if rows.len() != 3 {
        return Err(r.fail(path, format!("expected 3 rows, got {}", rows.len())));
    }
    let mut out = [[0.0; 2]; 3];
    for (i, row) in rows.iter().enumerate() {
        let at = format!("{path}[{i}]");
        let v = r.numbers(row, &at)?;
        if v.len() != 2 || v[0] >= v[1] {
            return Err(r.fail(
                &at,
                format!("expected [min, max] with min < max, got {v:?}"),
            ));
        }
        out[i] = [v[0], v[1]];
    }
    Ok(out)
}
