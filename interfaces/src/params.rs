//! One declaration per configuration parameter: [`config_section!`](crate::config_section)
//! turns `name: Type = default, range;` lines into the struct (serde, unknown keys refused,
//! missing keys defaulted), its `Default`, a range check that reports every value out of range
//! ([`RangeError`]) and an annotated TOML writer ([`annotated_toml`]) that prints any instance,
//! the defaults or a preset, with each field's documentation and range. The default file
//! `--print-default-config` prints is therefore never written by hand and cannot drift.

use serde::Serialize;
use thiserror::Error;

/// A value outside its range, or breaking a rule that relates it to another field.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("{field} = {value} is out of range: must be {rule}")]
pub struct RangeError {
    /// Dotted path of the field, e.g. `planner.egocircle.bins`.
    pub field: String,
    /// The value as written in TOML.
    pub value: String,
    /// What the value must be, e.g. `within (0, 2]` or `smaller than planner.projection.r_nom = 1`.
    pub rule: String,
}

impl RangeError {
    /// A broken cross-field rule, in the same style as a range check.
    pub fn rule(field: impl Into<String>, value: impl std::fmt::Display, rule: impl Into<String>) -> Self {
        Self { field: field.into(), value: value.to_string(), rule: rule.into() }
    }
}

/// A numeric interval, each end open or closed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// Lower end.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
    /// The lower end is excluded.
    pub lo_open: bool,
    /// The upper end is excluded.
    pub hi_open: bool,
}

impl Range {
    /// `[lo, hi]`.
    pub const fn closed(lo: f64, hi: f64) -> Self {
        Self { lo, hi, lo_open: false, hi_open: false }
    }

    /// `(lo, hi]`.
    pub const fn left_open(lo: f64, hi: f64) -> Self {
        Self { lo, hi, lo_open: true, hi_open: false }
    }

    /// `[lo, hi)`.
    pub const fn right_open(lo: f64, hi: f64) -> Self {
        Self { lo, hi, lo_open: false, hi_open: true }
    }

    /// `(lo, hi)`.
    pub const fn open(lo: f64, hi: f64) -> Self {
        Self { lo, hi, lo_open: true, hi_open: true }
    }

    /// Whether `x` lies in the range; NaN and infinities never do.
    pub fn contains(&self, x: f64) -> bool {
        x.is_finite()
            && if self.lo_open { x > self.lo } else { x >= self.lo }
            && if self.hi_open { x < self.hi } else { x <= self.hi }
    }
}

impl std::fmt::Display for Range {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let lo = if self.lo_open { "(" } else { "[" };
        // No value is infinite (they are refused), so an infinite end is an open one.
        if self.hi == f64::INFINITY {
            write!(f, "{lo}{}, inf)", self.lo)
        } else {
            write!(f, "{lo}{}, {}{}", self.lo, self.hi, if self.hi_open { ")" } else { "]" })
        }
    }
}

/// A number a [`Range`] can bound; an unset `Option` is in every range.
pub trait RangeValue {
    /// The value as `f64` (configuration integers are far below 2^53, so exactly), `None` if
    /// unset.
    fn number(&self) -> Option<f64>;
}

macro_rules! range_value {
    ($($t:ty),*) => {$(
        impl RangeValue for $t {
            #[allow(clippy::cast_precision_loss, clippy::cast_lossless)]
            fn number(&self) -> Option<f64> {
                Some(*self as f64)
            }
        }
    )*};
}
range_value!(f64, f32, u8, u16, u32, u64, usize, i8, i16, i32, i64);

impl<T: RangeValue> RangeValue for Option<T> {
    fn number(&self) -> Option<f64> {
        self.as_ref().and_then(RangeValue::number)
    }
}

/// Pushes a [`RangeError`] for `prefix.name` if `value` is outside `range`.
pub fn check_range<V: RangeValue>(value: V, range: Range, prefix: &str, name: &str, out: &mut Vec<RangeError>) {
    if let Some(x) = value.number()
        && !range.contains(x)
    {
        out.push(RangeError { field: join(prefix, name), value: x.to_string(), rule: format!("within {range}") });
    }
}

/// `prefix.name`, or `name` at the top level.
pub fn join(prefix: &str, name: &str) -> String {
    if prefix.is_empty() { name.to_owned() } else { format!("{prefix}.{name}") }
}

/// A configuration section declared with [`config_section!`](crate::config_section).
pub trait Section: Serialize {
    /// Pushes every value out of range, each named `prefix.field` (nested sections included).
    fn check_ranges(&self, prefix: &str, out: &mut Vec<RangeError>);

    /// Writes this instance's keys (documented) and then its subsections, under `prefix`.
    fn write_toml(&self, prefix: &str, out: &mut String);
}

/// The annotated TOML of `section` (the defaults, a preset, a loaded configuration): every key
/// with its documentation and range, in declaration order, keys before subsections.
pub fn annotated_toml<S: Section>(section: &S) -> String {
    let mut out = String::new();
    section.write_toml("", &mut out);
    out
}

/// Every value of `section` out of range (empty when valid).
pub fn range_errors<S: Section>(section: &S, prefix: &str) -> Vec<RangeError> {
    let mut out = Vec::new();
    section.check_ranges(prefix, &mut out);
    out
}

fn write_doc(docs: &[&str], range: Option<Range>, out: &mut String) {
    // Rust doc comments keep the space after `///`; the TOML comment keeps it too.
    for line in docs {
        out.push('#');
        out.push_str(line.trim_end());
        out.push('\n');
    }
    if let Some(r) = range {
        out.push_str(&format!("# Range: {r}.\n"));
    }
}

/// Writes `# doc` lines and `name = value`; a value TOML cannot hold (an unset `Option`) is
/// written as a commented-out key.
/// `ty` is the field's declared type: an `f32` is written as the `f32` it is (0.15, not the
/// 0.15000000596046448 its widening to `f64` would print).
pub fn write_value<T: Serialize>(
    value: &T,
    ty: &str,
    name: &str,
    docs: &[&str],
    range: Option<Range>,
    out: &mut String,
) {
    write_doc(docs, range, out);
    match toml::Value::try_from(value) {
        #[allow(clippy::cast_possible_truncation)]
        Ok(toml::Value::Float(x)) if ty.contains("f32") && x.is_finite() => {
            let mut text = (x as f32).to_string();
            if !text.contains(['.', 'e']) {
                text.push_str(".0");
            }
            out.push_str(&format!("{name} = {text}\n"));
        }
        Ok(v) => out.push_str(&format!("{name} = {v}\n")),
        Err(_) => out.push_str(&format!("# {name} = (unset)\n")),
    }
    out.push('\n');
}

/// Writes the header `[prefix.name]` (documented) and the section's own keys and subsections.
pub fn write_section<S: Section>(section: &S, prefix: &str, name: &str, docs: &[&str], out: &mut String) {
    let path = join(prefix, name);
    write_doc(docs, None, out);
    out.push_str(&format!("[{path}]\n"));
    section.write_toml(&path, out);
}

/// Writes a table not declared with \[`config_section!`\] (documented as a whole, its keys
/// as they serialise).
pub fn write_table<T: Serialize>(value: &T, prefix: &str, name: &str, docs: &[&str], out: &mut String) {
    let path = join(prefix, name);
    write_doc(docs, None, out);
    match toml::Table::try_from(value) {
        Ok(t) => write_plain(&t, &path, out),
        Err(_) => out.push_str(&format!("# [{path}] (unset)\n\n")),
    }
}

fn write_plain(table: &toml::Table, path: &str, out: &mut String) {
    out.push_str(&format!("[{path}]\n"));
    for (k, v) in table.iter().filter(|(_, v)| !v.is_table()) {
        out.push_str(&format!("{k} = {v}\n"));
    }
    out.push('\n');
    for (k, v) in table {
        if let toml::Value::Table(t) = v {
            write_plain(t, &join(path, k), out);
        }
    }
}

/// Declares a configuration section: one line per parameter gives its type, default and kind,
/// and its `///` documentation serves rustdoc and the annotated TOML alike.
///
/// ```
/// interfaces::config_section! {
///     /// `[demo]`
///     #[derive(Debug, Clone, PartialEq)]
///     pub struct Demo {
///         /// Cycle rate [Hz].
///         pub rate_hz: f64 = 20.0, left_open(0.0, 200.0);
///         /// Buffer length.
///         pub bins: usize = 512, closed(16, 8192);
///         /// A switch, a string, an enum or an `Option`: no range.
///         pub enabled: bool = true, any;
///     }
/// }
/// let d = Demo { rate_hz: 0.0, ..Demo::default() };
/// let e = interfaces::params::range_errors(&d, "demo");
/// assert_eq!(e[0].to_string(), "demo.rate_hz = 0 is out of range: must be within (0, 200]");
/// assert!(interfaces::params::annotated_toml(&Demo::default()).contains("bins = 512"));
/// ```
///
/// Kinds: `closed(lo, hi)`, `left_open(lo, hi)`, `right_open(lo, hi)` and `open(lo, hi)` for
/// numbers (an `Option` of a number is checked when set), `any` for values without a
/// range, `section` for a nested `config_section!` struct, `table` for any other nested
/// serialisable struct (checked by hand). Cross-field rules go in a hand-written check that
/// pushes [`RangeError`]s into the same list.
#[macro_export]
macro_rules! config_section {
    (
        $(#[$smeta:meta])*
        $vis:vis struct $name:ident {
            $(
                $(#[doc = $doc:literal])*
                $fvis:vis $field:ident : $ty:ty = $default:expr , $kind:ident $( ( $($arg:expr),* ) )? ;
            )*
        }
    ) => {
        $(#[$smeta])*
        #[derive(::serde::Serialize, ::serde::Deserialize)]
        #[serde(deny_unknown_fields, default)]
        $vis struct $name {
            $(
                $(#[doc = $doc])*
                #[doc = concat!("\n\nDefault `", stringify!($default), "`, ", stringify!($kind $( ( $($arg),* ) )?), ".")]
                $fvis $field: $ty,
            )*
        }

        impl ::core::default::Default for $name {
            fn default() -> Self {
                Self { $( $field: $default, )* }
            }
        }

        impl $crate::params::Section for $name {
            fn check_ranges(&self, prefix: &str, out: &mut ::std::vec::Vec<$crate::params::RangeError>) {
                let _ = (&prefix, &out);
                $( $crate::__param!(@check $kind $( ( $($arg),* ) )?, self.$field, prefix, stringify!($field), out); )*
            }

            fn write_toml(&self, prefix: &str, out: &mut ::std::string::String) {
                let _ = (&prefix, &out);
                $( $crate::__param!(@leaf $kind $( ( $($arg),* ) )?, self.$field, stringify!($ty), stringify!($field), &[$($doc),*], out); )*
                $( $crate::__param!(@nested $kind, self.$field, prefix, stringify!($field), &[$($doc),*], out); )*
            }
        }
    };
}

/// The per-kind parts of [`config_section!`].
#[doc(hidden)]
#[macro_export]
macro_rules! __param {
    (@check closed($lo:expr, $hi:expr), $v:expr, $p:expr, $n:expr, $out:expr) => {
        $crate::params::check_range($v, $crate::params::Range::closed($lo as f64, $hi as f64), $p, $n, $out)
    };
    (@check left_open($lo:expr, $hi:expr), $v:expr, $p:expr, $n:expr, $out:expr) => {
        $crate::params::check_range($v, $crate::params::Range::left_open($lo as f64, $hi as f64), $p, $n, $out)
    };
    (@check right_open($lo:expr, $hi:expr), $v:expr, $p:expr, $n:expr, $out:expr) => {
        $crate::params::check_range($v, $crate::params::Range::right_open($lo as f64, $hi as f64), $p, $n, $out)
    };
    (@check open($lo:expr, $hi:expr), $v:expr, $p:expr, $n:expr, $out:expr) => {
        $crate::params::check_range($v, $crate::params::Range::open($lo as f64, $hi as f64), $p, $n, $out)
    };
    (@check section, $v:expr, $p:expr, $n:expr, $out:expr) => {
        $crate::params::Section::check_ranges(&$v, &$crate::params::join($p, $n), $out)
    };
    (@check $other:ident, $v:expr, $p:expr, $n:expr, $out:expr) => {};

    (@leaf closed($lo:expr, $hi:expr), $v:expr, $t:expr, $n:expr, $d:expr, $out:expr) => {
        $crate::params::write_value(&$v, $t, $n, $d, Some($crate::params::Range::closed($lo as f64, $hi as f64)), $out)
    };
    (@leaf left_open($lo:expr, $hi:expr), $v:expr, $t:expr, $n:expr, $d:expr, $out:expr) => {
        $crate::params::write_value(
            &$v,
            $t,
            $n,
            $d,
            Some($crate::params::Range::left_open($lo as f64, $hi as f64)),
            $out,
        )
    };
    (@leaf right_open($lo:expr, $hi:expr), $v:expr, $t:expr, $n:expr, $d:expr, $out:expr) => {
        $crate::params::write_value(
            &$v,
            $t,
            $n,
            $d,
            Some($crate::params::Range::right_open($lo as f64, $hi as f64)),
            $out,
        )
    };
    (@leaf open($lo:expr, $hi:expr), $v:expr, $t:expr, $n:expr, $d:expr, $out:expr) => {
        $crate::params::write_value(&$v, $t, $n, $d, Some($crate::params::Range::open($lo as f64, $hi as f64)), $out)
    };
    (@leaf any, $v:expr, $t:expr, $n:expr, $d:expr, $out:expr) => {
        $crate::params::write_value(&$v, $t, $n, $d, None, $out)
    };
    (@leaf $other:ident, $v:expr, $t:expr, $n:expr, $d:expr, $out:expr) => {};

    (@nested section, $v:expr, $p:expr, $n:expr, $d:expr, $out:expr) => {
        $crate::params::write_section(&$v, $p, $n, $d, $out)
    };
    (@nested table, $v:expr, $p:expr, $n:expr, $d:expr, $out:expr) => {
        $crate::params::write_table(&$v, $p, $n, $d, $out)
    };
    (@nested $other:ident $( ( $($arg:expr),* ) )?, $v:expr, $p:expr, $n:expr, $d:expr, $out:expr) => {};
}

#[cfg(test)]
mod tests {
    use super::*;

    crate::config_section! {
        /// `[inner]`
        #[derive(Debug, Clone, PartialEq)]
        pub struct Inner {
            /// Band [rad].
            pub sigma: f64 = 0.3, left_open(0.0, 3.0);
            /// Bins.
            pub bins: usize = 512, closed(16, 8192);
        }
    }

    crate::config_section! {
        #[derive(Debug, Clone, PartialEq)]
        pub struct Outer {
            /// Rate [Hz].
            pub rate_hz: f64 = 20.0, closed(1, 200);
            /// Name.
            pub name: String = "a".into(), any;
            /// Unset by default.
            pub limit: Option<u32> = None, any;
            /// Single precision.
            pub gain: f32 = 0.15, closed(0, 1);
            /// The inner part.
            pub inner: Inner = Inner::default(), section;
            /// A foreign table.
            pub extra: std::collections::BTreeMap<String, u32> = [("k".to_owned(), 1)].into(), table;
        }
    }

    #[test]
    fn every_value_out_of_range_is_reported_with_field_value_and_range() {
        let o = Outer { rate_hz: f64::NAN, inner: Inner { sigma: 0.0, bins: 9000 }, ..Outer::default() };
        let text: Vec<String> = range_errors(&o, "").iter().map(ToString::to_string).collect();
        assert_eq!(
            text,
            [
                "rate_hz = NaN is out of range: must be within [1, 200]",
                "inner.sigma = 0 is out of range: must be within (0, 3]",
                "inner.bins = 9000 is out of range: must be within [16, 8192]",
            ]
        );
        assert!(range_errors(&Outer::default(), "x").is_empty());
        let e = range_errors(&Inner { sigma: 3.0000001, bins: 16 }, "planner.inner");
        assert_eq!(e.len(), 1);
        assert_eq!(e[0].field, "planner.inner.sigma");
    }

    #[test]
    fn the_annotated_toml_documents_every_key_and_parses_back_to_the_instance() {
        let o = Outer { rate_hz: 5.5, limit: Some(3), inner: Inner { sigma: 0.9, bins: 64 }, ..Outer::default() };
        let text = annotated_toml(&o);
        let back: Outer = toml::from_str(&text).unwrap();
        assert_eq!(back, o, "{text}");
        assert!(text.contains("# Rate [Hz].\n# Range: [1, 200].\nrate_hz = 5.5\n"), "{text}");
        assert!(text.contains("# The inner part.\n[inner]\n# Band [rad].\n# Range: (0, 3].\nsigma = 0.9\n"), "{text}");
        assert!(text.contains("[extra]\nk = 1\n"), "{text}");
        // Keys before tables, or they would land in the last table.
        assert!(text.find("limit = 3").unwrap() < text.find("[inner]").unwrap(), "{text}");
        assert!(text.contains("\ngain = 0.15\n"), "{text}");
        let unset = annotated_toml(&Outer::default());
        assert!(unset.contains("# limit = (unset)\n"), "{unset}");
        assert_eq!(toml::from_str::<Outer>(&unset).unwrap(), Outer::default());
    }

    #[test]
    fn ranges_print_and_contain_as_their_brackets_say() {
        assert_eq!(Range::left_open(0.0, f64::INFINITY).to_string(), "(0, inf)");
        assert_eq!(Range::right_open(0.0, 1.0).to_string(), "[0, 1)");
        assert!(!Range::right_open(0.0, 1.0).contains(1.0) && Range::right_open(0.0, 1.0).contains(0.0));
        assert!(!Range::open(-0.5, 0.5).contains(-0.5) && Range::open(-0.5, 0.5).contains(0.49));
        assert!(!Range::left_open(0.0, f64::INFINITY).contains(f64::INFINITY));
        let mut out = Vec::new();
        check_range(None::<f64>, Range::closed(1.0, 2.0), "", "jerk", &mut out);
        check_range(Some(0.5), Range::closed(1.0, 2.0), "", "jerk", &mut out);
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].to_string(), "jerk = 0.5 is out of range: must be within [1, 2]");
    }

    #[test]
    fn unknown_keys_are_refused_and_missing_ones_defaulted() {
        assert!(toml::from_str::<Inner>("sigmaa = 1").unwrap_err().to_string().contains("sigmaa"));
        assert_eq!(toml::from_str::<Inner>("bins = 20").unwrap(), Inner { bins: 20, ..Inner::default() });
    }
}
