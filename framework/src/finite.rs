//! A check that a value about to be written as a result holds no NaN or infinity: JSON writes
//! them as `null`, which a reader takes for "absent", so a success with a non-finite number in
//! it would read as a different answer (docs/decisions/0017-hardening.md).

use std::fmt::Display;

use serde::ser::{self, Serialize};

/// Where in a value a non-finite number was found, e.g. `samples[3].error_mm`.
///
/// # Example
/// ```
/// let e = steer_framework::check_finite(&[0.5, f64::INFINITY]).unwrap_err();
/// assert_eq!((e.path.as_str(), e.value), ("[1]", f64::INFINITY));
/// assert_eq!(e.to_string(), "`[1]` is inf, not a finite number");
/// ```
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("`{path}` is {value}, not a finite number")]
pub struct NonFinite {
    /// The field's path.
    pub path: String,
    /// The value found.
    pub value: f64,
}

impl ser::Error for NonFinite {
    fn custom<T: Display>(msg: T) -> Self {
        Self {
            path: msg.to_string(),
            value: f64::NAN,
        }
    }
}

/// Checks that every number in `value` is finite, as serde sees it (a missing value is an
/// `Option`, which is explicit; a NaN is not).
///
/// # Errors
/// [`NonFinite`] naming the first non-finite field.
///
/// # Example
/// ```
/// #[derive(serde::Serialize)]
/// struct Report { mean_mm: f64, errors_mm: Vec<f64>, converged_at_s: Option<f64> }
/// let ok = Report { mean_mm: 0.2, errors_mm: vec![0.1, 0.3], converged_at_s: None };
/// assert!(steer_framework::check_finite(&ok).is_ok());
/// let bad = Report { mean_mm: 0.2, errors_mm: vec![0.1, f64::NAN], converged_at_s: None };
/// let e = steer_framework::check_finite(&bad).unwrap_err();
/// assert_eq!(e.path, "errors_mm[1]");
/// ```
pub fn check_finite<T: Serialize + ?Sized>(value: &T) -> Result<(), NonFinite> {
    check_finite_except(value, &[])
}

/// [`check_finite`] except under the fields whose paths are in `skip` (e.g. `config`: a
/// result that echoes its settings may hold a tolerance set to infinity, i.e. off).
///
/// # Errors
/// [`NonFinite`] naming the first non-finite field outside `skip`.
///
/// # Example
/// ```
/// #[derive(serde::Serialize)]
/// struct Settings { tolerance: f64 }
/// #[derive(serde::Serialize)]
/// struct Report { mean_mm: f64, config: Settings }
/// let r = Report { mean_mm: 0.2, config: Settings { tolerance: f64::INFINITY } };
/// assert!(steer_framework::check_finite(&r).is_err());
/// assert!(steer_framework::finite::check_finite_except(&r, &["config"]).is_ok());
/// ```
pub fn check_finite_except<T: Serialize + ?Sized>(
    value: &T,
    skip: &[&str],
) -> Result<(), NonFinite> {
    value.serialize(Checker {
        path: String::new(),
        skip,
    })
}

/// A serializer that writes nothing and fails at the first non-finite number.
struct Checker<'s> {
    path: String,
    skip: &'s [&'s str],
}

impl<'s> Checker<'s> {
    fn field(&self, name: &str) -> Self {
        Self {
            path: if self.path.is_empty() {
                name.to_string()
            } else {
                format!("{}.{name}", self.path)
            },
            skip: self.skip,
        }
    }

    fn index(&self, k: usize) -> Self {
        Self {
            path: format!("{}[{k}]", self.path),
            skip: self.skip,
        }
    }

    fn skipped(&self) -> bool {
        self.skip.iter().any(|s| {
            self.path == *s
                || self
                    .path
                    .strip_prefix(s)
                    .is_some_and(|rest| rest.starts_with('.') || rest.starts_with('['))
        })
    }

    fn number(&self, v: f64) -> Result<(), NonFinite> {
        if v.is_finite() || self.skipped() {
            Ok(())
        } else {
            Err(NonFinite {
                path: if self.path.is_empty() {
                    "the value".into()
                } else {
                    self.path.clone()
                },
                value: v,
            })
        }
    }
}

/// The checker inside a sequence, a map or a struct.
struct Compound<'s> {
    at: Checker<'s>,
    next: usize,
    key: Option<String>,
}

impl<'s> Compound<'s> {
    fn new(at: Checker<'s>) -> Self {
        Self {
            at,
            next: 0,
            key: None,
        }
    }

    fn element<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), NonFinite> {
        let r = value.serialize(self.at.index(self.next));
        self.next += 1;
        r
    }
}

macro_rules! ok {
    ($($name:ident: $t:ty),*) => {
        $(fn $name(self, _: $t) -> Result<(), NonFinite> { Ok(()) })*
    };
}

impl<'s> ser::Serializer for Checker<'s> {
    type Ok = ();
    type Error = NonFinite;
    type SerializeSeq = Compound<'s>;
    type SerializeTuple = Compound<'s>;
    type SerializeTupleStruct = Compound<'s>;
    type SerializeTupleVariant = Compound<'s>;
    type SerializeMap = Compound<'s>;
    type SerializeStruct = Compound<'s>;
    type SerializeStructVariant = Compound<'s>;

    ok!(serialize_bool: bool, serialize_i8: i8, serialize_i16: i16, serialize_i32: i32,
        serialize_i64: i64, serialize_u8: u8, serialize_u16: u16, serialize_u32: u32,
        serialize_u64: u64, serialize_char: char, serialize_str: &str, serialize_bytes: &[u8],
        serialize_unit_struct: &'static str);

    fn serialize_f32(self, v: f32) -> Result<(), NonFinite> {
        self.number(f64::from(v))
    }
    fn serialize_f64(self, v: f64) -> Result<(), NonFinite> {
        self.number(v)
    }
    fn serialize_none(self) -> Result<(), NonFinite> {
        Ok(())
    }
    fn serialize_some<T: Serialize + ?Sized>(self, value: &T) -> Result<(), NonFinite> {
        value.serialize(self)
    }
    fn serialize_unit(self) -> Result<(), NonFinite> {
        Ok(())
    }
    fn serialize_unit_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
    ) -> Result<(), NonFinite> {
        Ok(())
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        value: &T,
    ) -> Result<(), NonFinite> {
        value.serialize(self)
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        value: &T,
    ) -> Result<(), NonFinite> {
        value.serialize(self.field(variant))
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<Compound<'s>, NonFinite> {
        Ok(Compound::new(self))
    }
    fn serialize_tuple(self, _: usize) -> Result<Compound<'s>, NonFinite> {
        Ok(Compound::new(self))
    }
    fn serialize_tuple_struct(self, _: &'static str, _: usize) -> Result<Compound<'s>, NonFinite> {
        Ok(Compound::new(self))
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        _: usize,
    ) -> Result<Compound<'s>, NonFinite> {
        Ok(Compound::new(self.field(variant)))
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Compound<'s>, NonFinite> {
        Ok(Compound::new(self))
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Compound<'s>, NonFinite> {
        Ok(Compound::new(self))
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        _: usize,
    ) -> Result<Compound<'s>, NonFinite> {
        Ok(Compound::new(self.field(variant)))
    }
}

/// The sequence-like compounds: each element is checked at its index.
macro_rules! elements {
    ($($kind:ident :: $method:ident),*) => {
        $(impl ser::$kind for Compound<'_> {
            type Ok = ();
            type Error = NonFinite;
            fn $method<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), NonFinite> {
                self.element(value)
            }
            fn end(self) -> Result<(), NonFinite> {
                Ok(())
            }
        })*
    };
}

elements!(
    SerializeSeq::serialize_element,
    SerializeTuple::serialize_element,
    SerializeTupleStruct::serialize_field,
    SerializeTupleVariant::serialize_field
);

impl ser::SerializeMap for Compound<'_> {
    type Ok = ();
    type Error = NonFinite;
    fn serialize_key<T: Serialize + ?Sized>(&mut self, key: &T) -> Result<(), NonFinite> {
        // keys are names (strings or numbers); only their text matters for the path
        self.key = Some(
            serde_json::to_value(key)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string).or(Some(v.to_string())))
                .unwrap_or_default(),
        );
        Ok(())
    }
    fn serialize_value<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), NonFinite> {
        let name = self.key.take().unwrap_or_default();
        value.serialize(self.at.field(&name))
    }
    fn end(self) -> Result<(), NonFinite> {
        Ok(())
    }
}

/// The struct-like compounds: each field is checked under its name.
macro_rules! fields {
    ($($kind:ident),*) => {
        $(impl ser::$kind for Compound<'_> {
            type Ok = ();
            type Error = NonFinite;
            fn serialize_field<T: Serialize + ?Sized>(
                &mut self,
                key: &'static str,
                value: &T,
            ) -> Result<(), NonFinite> {
                value.serialize(self.at.field(key))
            }
            fn end(self) -> Result<(), NonFinite> {
                Ok(())
            }
        })*
    };
}

fields!(SerializeStruct, SerializeStructVariant);
