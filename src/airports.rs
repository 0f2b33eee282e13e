//! OurAirports runway data → a MASC sites file (`masc sites --ourairports`).
//!
//! OurAirports (<https://ourairports.com/data/>, public domain) lists every
//! runway it knows as one row of `runways.csv` with both of its ends: "le"
//! (the low-numbered end) and "he" (the high-numbered end), each with its
//! threshold coordinates, elevation, true heading and displaced threshold.
//! Every end that can be placed becomes one geodetic `[[site]]` of the format
//! [`crate::params::SiteSet::load`] reads: the aircraft lands from that end's
//! landing threshold towards that end's heading. The other direction is the
//! other end's own site, so every site says `reciprocal = false`.
//!
//! Conventions, from OurAirports' data dictionary and the sites format:
//! - `le_heading_degT` is the true heading of a landing on the le end (from
//!   the le threshold towards the he end), `he_heading_degT` the reverse.
//! - `*_displaced_threshold_ft` is how far the landing threshold of that end
//!   lies inside the runway, along its landing direction; the distance
//!   available for landing shrinks by as much.
//! - Elevations are feet above mean sea level; `alt_m` of a site is metres
//!   AMSL.
//!
//! Everything here is pure: text in, sites and the list of what was skipped
//! (with the line of every skipped row) out. The CLI reads the files, prints
//! the reports and writes the result.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::fmt;

use crate::geo::{Geodetic, LocalFrame, LocalPosition};

/// International foot, m (exact by definition).
pub const FT_TO_M: f64 = 0.3048;

/// Mean Earth radius (IUGG R1), m: the sphere of the `--radius-km` test.
pub const EARTH_MEAN_RADIUS_M: f64 = 6_371_008.8;

/// The largest meaningful `--radius-km`: half the Earth's circumference
/// (20 015 km on the mean sphere) rounded up; it keeps every point.
pub const MAX_RADIUS_KM: f64 = 20_100.0;

/// How many skips of one reason the CLI lists line by line before it only
/// counts them (a worldwide file without airports.csv has thousands of
/// strips without coordinates that cannot be placed in or out of the area).
pub const LISTED_PER_REASON: usize = 20;

/// How far a runway end's data heading may differ from the bearing between
/// its two ends' coordinates before it is reported, degrees. OurAirports
/// rounds many headings to whole degrees and some ends' coordinates are off
/// by metres: the real excerpt differs by up to 1.8° (00CA 04). A magnetic
/// heading given as true is off by the declination (13° around New York).
pub const HEADING_MISMATCH_DEG: f64 = 3.0;

/// Surfaces accepted by default, as upper-case prefixes of a word of the
/// surface text (see [`SurfaceSet`]). Hard surfaces (asphalt, bitumen,
/// concrete, partly paved "PEM") and the usual unpaved ones a light aircraft
/// lands on (turf, grass, gravel, dirt, graded earth, clay).
pub const DEFAULT_SURFACES: &[&str] = &[
    "ASP", "BIT", "CON", "PEM", "PAVED", "TARMAC", "TURF", "GRS", "GRASS", "GRE", "GRV", "GRAVEL",
    "GVL", "DIRT", "EARTH", "CLAY",
];

/// Never accepted, whatever `--surface` says: a landing on water is a
/// ditching, which the planner does not model.
pub const REFUSED_SURFACES: &[&str] = &["WATER"];

// Limits of the sites format, mirrored from the checks of
// `params::scenario::resolve_sites` so that every site written loads
// (tests/ourairports.rs loads the output with `SiteSet::load`).
const MASC_MIN_LENGTH_M: f64 = 20.0;
const MASC_MAX_LENGTH_M: f64 = 10_000.0;
const MASC_MIN_WIDTH_M: f64 = 2.0;
const MASC_MAX_WIDTH_M: f64 = 500.0;
const MASC_MIN_ALT_M: f64 = -500.0;
const MASC_MAX_ALT_M: f64 = 9000.0;

/// Columns of runways.csv this module reads (the real file has more).
const RUNWAY_COLUMNS: &[&str] = &[
    "airport_ident",
    "length_ft",
    "width_ft",
    "surface",
    "closed",
    "le_ident",
    "le_latitude_deg",
    "le_longitude_deg",
    "le_elevation_ft",
    "le_heading_degT",
    "le_displaced_threshold_ft",
    "he_ident",
    "he_latitude_deg",
    "he_longitude_deg",
    "he_elevation_ft",
    "he_heading_degT",
    "he_displaced_threshold_ft",
];

/// Columns of airports.csv this module needs.
const AIRPORT_COLUMNS: &[&str] = &["ident", "type", "name", "elevation_ft"];

/// The module's errors: the input as a whole is unusable.
#[derive(Debug, thiserror::Error)]
pub enum SitesError {
    #[error("{file}: empty file, expected OurAirports' header line")]
    Empty { file: String },
    #[error("{file}: line 1 (header): no column `{column}`; OurAirports' {what} has one")]
    MissingColumn {
        file: String,
        column: &'static str,
        what: &'static str,
    },
    #[error("{file}: line 1 (header): malformed: {message}")]
    BadHeader { file: String, message: String },
    #[error("{file}: no usable runway end in {rows} data rows, nothing to write ({summary})")]
    NoUsableRows {
        file: String,
        rows: usize,
        summary: String,
    },
    #[error("{file}: no runway end within {radius_km} km of {near_lat_deg}, {near_lon_deg}: {outside} runways or runway ends lie farther ({summary})")]
    NothingInArea {
        file: String,
        radius_km: f64,
        near_lat_deg: f64,
        near_lon_deg: f64,
        outside: usize,
        summary: String,
    },
    #[error("--near {value:?}: {why}")]
    BadNear { value: String, why: String },
    #[error("--radius-km {0}: must be above 0 and at most {max} km (half the Earth's circumference)", max = MAX_RADIUS_KM)]
    BadRadius(f64),
    #[error("--min-length-m {0}: must be 0–{max} m", max = MASC_MAX_LENGTH_M)]
    BadMinLength(f64),
    #[error("--surface {0:?}: expected a comma-separated list of surface words, e.g. ASP,CON,TURF (or * for any)")]
    BadSurface(String),
}

// ---------------------------------------------------------------------------
// CSV (RFC 4180): fields separated by commas, records by line ends (LF or
// CRLF); a field in double quotes may hold commas, line ends and doubled
// quotes ("").

/// One record of a CSV file.
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    /// Line the record starts on, 1-based (the header is line 1). A quoted
    /// field with line ends makes the next record start further down.
    pub line: usize,
    pub fields: Vec<String>,
}

/// A record that could not be read.
#[derive(Debug, Clone, PartialEq)]
pub struct BadRecord {
    pub line: usize,
    pub message: String,
}

/// Splits CSV text into records. Blank lines are ignored. A quote inside an
/// unquoted field is kept as text (common in hand-edited files).
///
/// A record is bad when text follows a closing quote before the next comma
/// or when a quote never closes; a record whose quotes run over a line end
/// is also bad when it comes out with another number of fields than the
/// first record (the header). A bad record is reported on the line it
/// starts and reading resumes on the next line: one stray quote must not
/// swallow the rows after it (in OurAirports' files, where every string is
/// quoted, it would close on the next line's first quote).
pub fn parse_csv(text: &str) -> Vec<Result<Record, BadRecord>> {
    let mut rest = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut out = Vec::new();
    let mut header_len = None;
    let mut line = 1;
    while !rest.is_empty() {
        let raw = read_record(rest);
        let fields = match (raw.fields, raw.multiline_field) {
            (Ok(fields), Some(n)) if header_len.is_some_and(|len| len != fields.len()) => {
                Err(runaway_quote(n))
            }
            (fields, _) => fields,
        };
        match fields {
            Ok(fields) => {
                if !(fields.len() == 1 && fields[0].trim().is_empty()) {
                    header_len.get_or_insert(fields.len());
                    out.push(Ok(Record { line, fields }));
                }
                line += rest[..raw.len].matches('\n').count();
                rest = &rest[raw.len..];
            }
            Err(message) => {
                out.push(Err(BadRecord { line, message }));
                line += 1;
                rest = rest.split_once('\n').map_or("", |(_, next)| next);
            }
        }
    }
    out
}

fn runaway_quote(field: usize) -> String {
    format!(
        "field {field} opens a quote that does not close on its line (read across line ends, \
         the record is malformed); reading resumes on the next line"
    )
}

/// The record at the start of some CSV text.
struct RawRecord {
    /// The fields, or why the record is bad.
    fields: Result<Vec<String>, String>,
    /// Bytes read, the record's line end included.
    len: usize,
    /// The first field (1-based) whose quotes hold a line end: a record that
    /// reads may still be a runaway quote, which its field count tells.
    multiline_field: Option<usize>,
}

fn read_record(text: &str) -> RawRecord {
    let mut chars = text.char_indices().peekable();
    let mut fields = Vec::new();
    let mut field = String::new();
    let mut multiline_field = None;
    let bad = |why: String| RawRecord {
        fields: Err(why),
        len: text.len(),
        multiline_field: None,
    };
    loop {
        let n = fields.len() + 1;
        if chars.next_if(|&(_, c)| c == '"').is_some() {
            loop {
                match chars.next() {
                    Some((_, '"')) if chars.next_if(|&(_, c)| c == '"').is_some() => {
                        field.push('"');
                    }
                    Some((_, '"')) => break,
                    Some((_, c)) => {
                        if c == '\n' {
                            multiline_field.get_or_insert(n);
                        }
                        field.push(c);
                    }
                    None => {
                        return bad(format!("field {n} opens a quote that never closes"));
                    }
                }
            }
            chars.next_if(|&(_, c)| c == '\r');
            if !matches!(chars.peek(), None | Some((_, ',' | '\n'))) {
                return bad(multiline_field.map_or_else(
                    || format!("field {n}: text after its closing quote"),
                    runaway_quote,
                ));
            }
        } else {
            while let Some((_, c)) = chars.next_if(|&(_, c)| c != ',' && c != '\n') {
                field.push(c);
            }
            // CRLF: the CR is part of the line end, not of the last field.
            if chars.peek().is_none_or(|&(_, c)| c == '\n') && field.ends_with('\r') {
                field.pop();
            }
        }
        fields.push(std::mem::take(&mut field));
        match chars.next() {
            Some((_, ',')) => {}
            end => {
                return RawRecord {
                    fields: Ok(fields),
                    len: end.map_or(text.len(), |(i, _)| i + 1),
                    multiline_field,
                }
            }
        }
    }
}

/// Column positions by header name (trimmed, compared case-insensitively:
/// the order and the other columns do not matter).
struct Header {
    index: HashMap<String, usize>,
    len: usize,
}

impl Header {
    fn read(
        records: &mut std::vec::IntoIter<Result<Record, BadRecord>>,
        file: &str,
        needed: &'static [&'static str],
        what: &'static str,
    ) -> Result<Self, SitesError> {
        let header = match records.next() {
            None => {
                return Err(SitesError::Empty {
                    file: file.to_string(),
                })
            }
            Some(Err(bad)) => {
                return Err(SitesError::BadHeader {
                    file: file.to_string(),
                    message: bad.message,
                })
            }
            Some(Ok(r)) => r,
        };
        let index: HashMap<String, usize> = header
            .fields
            .iter()
            .enumerate()
            .map(|(i, name)| (name.trim().to_ascii_lowercase(), i))
            .collect();
        if let Some(column) = needed
            .iter()
            .find(|c| !index.contains_key(&c.to_ascii_lowercase()))
        {
            return Err(SitesError::MissingColumn {
                file: file.to_string(),
                column,
                what,
            });
        }
        Ok(Self {
            index,
            len: header.fields.len(),
        })
    }

    fn has(&self, column: &str) -> bool {
        self.index.contains_key(&column.to_ascii_lowercase())
    }

    /// The trimmed text of `column` ("" when the file has no such column).
    fn text<'r>(&self, record: &'r Record, column: &str) -> &'r str {
        self.index
            .get(&column.to_ascii_lowercase())
            .and_then(|&i| record.fields.get(i))
            .map_or("", |s| s.trim())
    }

    /// `column` as a number: `None` when empty.
    fn number(&self, record: &Record, column: &'static str) -> Result<Option<f64>, SkipReason> {
        let text = self.text(record, column);
        if text.is_empty() {
            return Ok(None);
        }
        match text.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(Some(v)),
            _ => Err(SkipReason::BadValue {
                column,
                value: text.to_string(),
                why: "not a number",
            }),
        }
    }

    /// A number that must lie in `min..=max`.
    fn number_in(
        &self,
        record: &Record,
        column: &'static str,
        min: f64,
        max: f64,
        why: &'static str,
    ) -> Result<Option<f64>, SkipReason> {
        match self.number(record, column)? {
            Some(v) if !(min..=max).contains(&v) => Err(SkipReason::BadValue {
                column,
                value: self.text(record, column).to_string(),
                why,
            }),
            v => Ok(v),
        }
    }

    /// OurAirports' 0/1 flags; empty counts as 0.
    fn flag(&self, record: &Record, column: &'static str) -> Result<bool, SkipReason> {
        match self.text(record, column) {
            "" | "0" => Ok(false),
            "1" => Ok(true),
            other => Err(SkipReason::BadValue {
                column,
                value: other.to_string(),
                why: "expected 0 or 1",
            }),
        }
    }

    fn check_len(&self, record: &Record) -> Result<(), SkipReason> {
        if record.fields.len() == self.len {
            Ok(())
        } else {
            Err(SkipReason::Malformed(format!(
                "{} fields, the header has {}",
                record.fields.len(),
                self.len
            )))
        }
    }
}

// ---------------------------------------------------------------------------
// What was skipped and why.

/// Whether a skip concerns a whole runway row or one of its ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scope {
    Row,
    End,
}

/// Why a row or a runway end gave no site.
#[derive(Debug, Clone, PartialEq)]
pub enum SkipReason {
    /// Wrong number of fields or broken quoting.
    Malformed(String),
    /// A value that does not parse or lies out of range.
    BadValue {
        column: &'static str,
        value: String,
        why: &'static str,
    },
    /// A field the site needs is empty.
    MissingField(&'static str),
    ClosedRunway,
    /// airports.csv gives the airport type "closed".
    ClosedAirport,
    /// The surface is water, unknown or not in the accepted set.
    Surface(String),
    /// Neither end has coordinates and no airports.csv places the airport:
    /// the row can be put neither in nor out of the area.
    NotPlaced,
    /// The end has no threshold coordinates: it cannot be placed.
    NoCoordinates,
    /// No heading, neither from the data nor from the other end.
    NoHeading,
    /// No elevation of either end nor of the airport.
    NoElevation,
    /// The displaced threshold leaves no runway to land on.
    DisplacedPastEnd {
        displaced_m: f64,
        length_m: f64,
    },
    /// Shorter than `--min-length-m` after the displaced threshold.
    TooShort {
        usable_m: f64,
        min_m: f64,
    },
    /// The landing threshold lies beyond `--radius-km` (counted, not listed).
    OutsideRadius,
    /// A value the sites format refuses (see [`crate::params::SiteSet`]).
    OutsideMascLimits(String),
    /// airports.csv lists the same ident again; the first row wins.
    DuplicateAirport,
}

impl SkipReason {
    /// The heading this reason is counted under in the summary.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Malformed(_) => "malformed row",
            Self::BadValue { .. } => "unparsable value",
            Self::MissingField(_) => "missing field",
            Self::ClosedRunway => "closed runway",
            Self::ClosedAirport => "closed airport",
            Self::Surface(_) => "surface not accepted",
            Self::NotPlaced => "cannot be placed",
            Self::NoCoordinates => "no threshold coordinates",
            Self::NoHeading => "no heading",
            Self::NoElevation => "no elevation",
            Self::DisplacedPastEnd { .. } => "displaced threshold past the runway's end",
            Self::TooShort { .. } => "shorter than --min-length-m",
            Self::OutsideRadius => "outside --radius-km",
            Self::OutsideMascLimits(_) => "outside the sites format's limits",
            Self::DuplicateAirport => "duplicate airport",
        }
    }

    /// Whether each occurrence is worth a line of its own (an end outside
    /// the area is only counted: a worldwide file has tens of thousands).
    pub fn listed(&self) -> bool {
        !matches!(self, Self::OutsideRadius)
    }
}

impl fmt::Display for SkipReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Malformed(m) => write!(f, "malformed row: {m}"),
            Self::BadValue { column, value, why } => {
                write!(f, "column {column}: {value:?}: {why}")
            }
            Self::MissingField(column) => write!(f, "column {column} is empty"),
            Self::ClosedRunway => write!(f, "closed runway (closed = 1)"),
            Self::ClosedAirport => write!(f, "closed airport (type \"closed\" in airports.csv)"),
            Self::Surface(why) => write!(f, "surface {why}"),
            Self::NotPlaced => write!(
                f,
                "no coordinates at either end and no airport position from airports.csv: \
                 cannot be placed in or out of the area"
            ),
            Self::NoCoordinates => write!(f, "no threshold coordinates, cannot be placed"),
            Self::NoHeading => write!(
                f,
                "no heading, and the other end has neither coordinates to compute it from \
                 nor a heading"
            ),
            Self::NoElevation => write!(
                f,
                "no elevation: both ends' are empty and no airports.csv gives the airport's"
            ),
            Self::DisplacedPastEnd {
                displaced_m,
                length_m,
            } => write!(
                f,
                "displaced threshold {displaced_m:.0} m on a {length_m:.0} m runway"
            ),
            Self::TooShort { usable_m, min_m } => {
                write!(f, "{usable_m:.0} m available, shorter than {min_m:.0} m")
            }
            Self::OutsideRadius => write!(f, "outside the --radius-km"),
            Self::OutsideMascLimits(why) => write!(f, "{why}"),
            Self::DuplicateAirport => write!(f, "ident listed before, first row kept"),
        }
    }
}

/// One skipped row or runway end.
#[derive(Debug, Clone, PartialEq)]
pub struct Skip {
    /// Line of the row, 1-based; the header is line 1.
    pub line: usize,
    pub scope: Scope,
    /// "KJST 10/28" (a row), "00CA 22" (an end); "" if the row was unreadable.
    pub what: String,
    pub reason: SkipReason,
}

impl fmt::Display for Skip {
    /// `line 7: KJST 10/28: closed runway (closed = 1)`; the caller prefixes
    /// the file name.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.what.is_empty() {
            write!(f, "line {}: {}", self.line, self.reason)
        } else {
            write!(f, "line {}: {}: {}", self.line, self.what, self.reason)
        }
    }
}

/// Counts of skips by reason, in a stable order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Summary {
    /// (rows, runway ends) skipped, by [`SkipReason::kind`].
    pub by_kind: BTreeMap<&'static str, (usize, usize)>,
}

impl Summary {
    pub fn of(skips: &[Skip]) -> Self {
        let mut by_kind = BTreeMap::new();
        for s in skips {
            let e: &mut (usize, usize) = by_kind.entry(s.reason.kind()).or_default();
            match s.scope {
                Scope::Row => e.0 += 1,
                Scope::End => e.1 += 1,
            }
        }
        Self { by_kind }
    }
}

impl fmt::Display for Summary {
    /// `2 rows closed runway; 3 runway ends no elevation`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.by_kind.is_empty() {
            return write!(f, "nothing skipped");
        }
        let plural =
            |n: usize, one: &str, many: &str| format!("{n} {}", if n == 1 { one } else { many });
        let parts: Vec<String> = self
            .by_kind
            .iter()
            .map(|(kind, &(rows, ends))| {
                let count = match (rows, ends) {
                    (r, 0) => plural(r, "row", "rows"),
                    (0, e) => plural(e, "runway end", "runway ends"),
                    (r, e) => format!(
                        "{} and {}",
                        plural(r, "row", "rows"),
                        plural(e, "runway end", "runway ends")
                    ),
                };
                format!("{count}: {kind}")
            })
            .collect();
        write!(f, "{}", parts.join("; "))
    }
}

// ---------------------------------------------------------------------------
// Options.

/// Which surfaces are landable. OurAirports' surfaces are free text ("ASP",
/// "ASPH-G", "Asphalt", "TURF-F", "Concrete - Grooved", "Turf/Dirt"), so the
/// text is split into words at every character that is not a letter or a
/// digit, and a surface is accepted when one of its words starts with one of
/// the accepted prefixes (case-insensitively) and none starts with WATER.
/// An empty or unrecognised surface is refused: it could be water, snow or a
/// ploughed field; `*` accepts it (never water).
#[derive(Debug, Clone, PartialEq)]
pub enum SurfaceSet {
    /// [`DEFAULT_SURFACES`].
    Default,
    /// Upper-case prefixes given with `--surface`, replacing the default.
    Listed(Vec<String>),
    /// `--surface '*'`: any surface but water, the empty one included.
    Any,
}

impl SurfaceSet {
    /// Parses `--surface LIST`.
    ///
    /// # Errors
    /// An empty list or an entry that is not a single word of letters and
    /// digits (`*` alone stands for any surface).
    pub fn parse(list: &str) -> Result<Self, SitesError> {
        let entries: Vec<&str> = list
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .collect();
        if entries == ["*"] {
            return Ok(Self::Any);
        }
        if entries.is_empty()
            || entries
                .iter()
                .any(|e| !e.chars().all(|c| c.is_ascii_alphanumeric()))
        {
            return Err(SitesError::BadSurface(list.to_string()));
        }
        Ok(Self::Listed(
            entries.iter().map(|e| e.to_ascii_uppercase()).collect(),
        ))
    }

    /// `Ok` when `surface` is landable, else why not.
    pub fn check(&self, surface: &str) -> Result<(), String> {
        let words: Vec<String> = surface
            .split(|c: char| !c.is_alphanumeric())
            .filter(|w| !w.is_empty())
            .map(str::to_uppercase)
            .collect();
        if any_word_starts_with(&words, REFUSED_SURFACES.iter().copied()) {
            return Err(format!("{surface:?}: water is never a landing site"));
        }
        let accepted = match self {
            Self::Any => true,
            Self::Default => any_word_starts_with(&words, DEFAULT_SURFACES.iter().copied()),
            Self::Listed(list) => any_word_starts_with(&words, list.iter().map(String::as_str)),
        };
        match (accepted, surface.is_empty()) {
            (true, _) => Ok(()),
            (false, true) => Err("unknown (empty): could be anything".to_string()),
            (false, false) => Err(format!("{surface:?} not in the accepted set")),
        }
    }

    /// For the header comment.
    pub fn describe(&self) -> String {
        match self {
            Self::Default => format!("default ({})", DEFAULT_SURFACES.join(", ")),
            Self::Listed(list) => list.join(", "),
            Self::Any => "any but water".to_string(),
        }
    }
}

fn any_word_starts_with<'a>(words: &[String], prefixes: impl IntoIterator<Item = &'a str>) -> bool {
    prefixes
        .into_iter()
        .any(|p| words.iter().any(|w| w.starts_with(p)))
}

/// Which runway ends to keep.
#[derive(Debug, Clone, PartialEq)]
pub struct Filter {
    /// Centre of the area, degrees.
    pub near_lat_deg: f64,
    pub near_lon_deg: f64,
    /// Great-circle distance on the mean sphere from the centre to a landing
    /// threshold, m (a sphere is within 0.5 % of WGS-84 distances: plenty for
    /// choosing which airports to consider).
    pub radius_m: f64,
    /// Shortest length available for landing, m (0 = no limit beyond the
    /// sites format's 20 m).
    pub min_length_m: f64,
    pub surfaces: SurfaceSet,
}

impl Filter {
    /// From the CLI's `--near LAT,LON`, `--radius-km`, `--min-length-m` and
    /// `--surface`.
    ///
    /// # Errors
    /// `--near` not two numbers in range, a radius ≤ 0 or above
    /// [`MAX_RADIUS_KM`], a negative or absurd minimum length, a bad list.
    pub fn from_cli(
        near: &str,
        radius_km: f64,
        min_length_m: Option<f64>,
        surface: Option<&str>,
    ) -> Result<Self, SitesError> {
        let bad = |why: &str| SitesError::BadNear {
            value: near.to_string(),
            why: why.to_string(),
        };
        let (lat, lon) = near
            .split_once(',')
            .ok_or_else(|| bad("expected LAT,LON in degrees, e.g. 40.70,-74.00"))?;
        let parse = |s: &str| s.trim().parse::<f64>().ok().filter(|v| v.is_finite());
        let lat = parse(lat).ok_or_else(|| bad("latitude is not a number"))?;
        let lon = parse(lon).ok_or_else(|| bad("longitude is not a number"))?;
        if !(-90.0..=90.0).contains(&lat) {
            return Err(bad("latitude must be −90…90°"));
        }
        if !(-180.0..=180.0).contains(&lon) {
            return Err(bad("longitude must be −180…180°"));
        }
        if !(radius_km > 0.0 && radius_km <= MAX_RADIUS_KM) {
            return Err(SitesError::BadRadius(radius_km));
        }
        let min_length_m = min_length_m.unwrap_or(0.0);
        if !(0.0..=MASC_MAX_LENGTH_M).contains(&min_length_m) {
            return Err(SitesError::BadMinLength(min_length_m));
        }
        let surfaces = match surface {
            Some(list) => SurfaceSet::parse(list)?,
            None => SurfaceSet::Default,
        };
        Ok(Self {
            near_lat_deg: lat,
            near_lon_deg: lon,
            radius_m: radius_km * 1000.0,
            min_length_m,
            surfaces,
        })
    }

    fn distance_m(&self, lat_deg: f64, lon_deg: f64) -> f64 {
        great_circle_m(self.near_lat_deg, self.near_lon_deg, lat_deg, lon_deg)
    }

    fn contains(&self, lat_deg: f64, lon_deg: f64) -> bool {
        self.distance_m(lat_deg, lon_deg) <= self.radius_m
    }
}

/// Haversine distance on the mean sphere, m. Well conditioned for the short
/// distances that matter here, unlike the spherical law of cosines.
pub fn great_circle_m(lat1_deg: f64, lon1_deg: f64, lat2_deg: f64, lon2_deg: f64) -> f64 {
    let (p1, p2) = (lat1_deg.to_radians(), lat2_deg.to_radians());
    let dp = p2 - p1;
    let dl = (lon2_deg - lon1_deg).to_radians();
    let h = (dp / 2.0).sin().powi(2) + p1.cos() * p2.cos() * (dl / 2.0).sin().powi(2);
    2.0 * EARTH_MEAN_RADIUS_M * h.sqrt().min(1.0).asin()
}

// ---------------------------------------------------------------------------
// airports.csv

/// What airports.csv says about one airport.
#[derive(Debug, Clone, PartialEq)]
pub struct Airport {
    pub name: String,
    /// Airport elevation, ft AMSL: the fallback for an end without one.
    pub elevation_ft: Option<f64>,
    /// Airport reference point, degrees, if the file has those columns; it
    /// tells whether a runway without coordinates lies in the area at all.
    pub lat_deg: Option<f64>,
    pub lon_deg: Option<f64>,
    /// Type "closed".
    pub closed: bool,
}

/// airports.csv by ident.
#[derive(Debug, Clone, Default)]
pub struct Airports {
    pub by_ident: HashMap<String, Airport>,
    /// Rows of airports.csv that could not be used.
    pub skips: Vec<Skip>,
}

/// Reads OurAirports' airports.csv (columns ident, type, name, elevation_ft;
/// latitude_deg and longitude_deg if present).
///
/// # Errors
/// An empty file or a header without one of the needed columns; bad rows are
/// listed in [`Airports::skips`] instead.
pub fn parse_airports(text: &str, file: &str) -> Result<Airports, SitesError> {
    let mut records = parse_csv(text).into_iter();
    let h = Header::read(&mut records, file, AIRPORT_COLUMNS, "airports.csv")?;
    let has_position = h.has("latitude_deg") && h.has("longitude_deg");
    let mut airports = Airports::default();
    for r in records {
        let parsed = r
            .map_err(|bad| (bad.line, String::new(), SkipReason::Malformed(bad.message)))
            .and_then(|rec| {
                let ident = h.text(&rec, "ident").to_string();
                let fail = |reason| (rec.line, ident.clone(), reason);
                h.check_len(&rec).map_err(fail)?;
                if ident.is_empty() {
                    return Err(fail(SkipReason::MissingField("ident")));
                }
                let elevation_ft = h.number(&rec, "elevation_ft").map_err(fail)?;
                let (lat_deg, lon_deg) = if has_position {
                    (
                        h.number_in(&rec, "latitude_deg", -90.0, 90.0, "must be −90…90°")
                            .map_err(fail)?,
                        h.number_in(&rec, "longitude_deg", -180.0, 180.0, "must be −180…180°")
                            .map_err(fail)?,
                    )
                } else {
                    (None, None)
                };
                let airport = Airport {
                    name: h.text(&rec, "name").to_string(),
                    elevation_ft,
                    lat_deg,
                    lon_deg,
                    closed: h.text(&rec, "type").eq_ignore_ascii_case("closed"),
                };
                Ok((rec.line, ident, airport))
            });
        match parsed {
            Ok((line, ident, airport)) => match airports.by_ident.entry(ident) {
                std::collections::hash_map::Entry::Occupied(seen) => airports.skips.push(Skip {
                    line,
                    scope: Scope::Row,
                    what: seen.key().clone(),
                    reason: SkipReason::DuplicateAirport,
                }),
                std::collections::hash_map::Entry::Vacant(slot) => {
                    slot.insert(airport);
                }
            },
            Err((line, what, reason)) => airports.skips.push(Skip {
                line,
                scope: Scope::Row,
                what,
                reason,
            }),
        }
    }
    Ok(airports)
}

// ---------------------------------------------------------------------------
// runways.csv → sites

/// Where a site's heading came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeadingFrom {
    /// The end's `*_heading_degT`.
    Data,
    /// The true bearing from this end's coordinates to the other end's.
    Ends,
    /// The other end's `*_heading_degT` + 180°: this end has no heading and
    /// the other end no coordinates.
    OtherEnd,
}

/// Where a site's elevation came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ElevationFrom {
    /// The end's `*_elevation_ft`.
    RunwayEnd,
    /// The other end's `*_elevation_ft`: the same runway's other end is a
    /// closer guess than the airport's elevation, which may be another
    /// runway's.
    OtherEnd,
    /// The airport's `elevation_ft` in airports.csv.
    Airport,
}

/// One runway end ready to be written as a `[[site]]`. Angles stay in
/// degrees: they go straight into a file a person reads.
#[derive(Debug, Clone, PartialEq)]
pub struct RunwayEndSite {
    /// "KLAX 07L": airport ident and end ident, unique in the output.
    pub name: String,
    pub airport_ident: String,
    /// From airports.csv, when given and listed there.
    pub airport_name: Option<String>,
    /// "07L/25R".
    pub runway: String,
    pub surface: String,
    /// Line of the row in runways.csv.
    pub line: usize,
    /// The landing threshold (after the displacement), degrees.
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Threshold elevation, m AMSL.
    pub alt_m: f64,
    pub elevation_from: ElevationFrom,
    /// True direction of landing, degrees in [0, 360).
    pub heading_deg: f64,
    pub heading_from: HeadingFrom,
    /// True bearing from this end's coordinates to the other end's, degrees
    /// in [0, 360), when both have (distinct) coordinates.
    pub ends_bearing_deg: Option<f64>,
    /// How far the landing threshold lies inside the runway, m.
    pub displaced_m: f64,
    /// Length available for landing (runway length less the displacement), m.
    pub length_m: f64,
    pub width_m: f64,
    /// From the `--near` point, m.
    pub distance_m: f64,
}

/// The result of reading runways.csv.
#[derive(Debug, Clone)]
pub struct Extraction {
    /// The file name used in messages.
    pub file: String,
    /// Data rows read (the header and blank lines not counted).
    pub rows: usize,
    pub sites: Vec<RunwayEndSite>,
    /// Every row or end that gave no site, in file order.
    pub skips: Vec<Skip>,
    /// The filter applied, for the error and the header comment.
    pub filter: Filter,
}

impl Extraction {
    pub fn summary(&self) -> Summary {
        Summary::of(&self.skips)
    }

    /// One line per site whose data heading disagrees with the bearing
    /// between its two ends by more than [`HEADING_MISMATCH_DEG`]: the site
    /// keeps the data's heading, but one of the two is wrong.
    pub fn warnings(&self) -> Vec<String> {
        self.sites
            .iter()
            .filter_map(|s| {
                let ends_deg = s.heading_mismatch()?;
                Some(format!(
                    "line {}: {}: heading {:.1}° in the data, {ends_deg:.1}° from the two ends' \
                     coordinates; the data's is used, check which is right",
                    s.line, s.name, s.heading_deg
                ))
            })
            .collect()
    }

    /// `Ok` when there is something to write.
    ///
    /// # Errors
    /// No site: [`SitesError::NothingInArea`] when usable ends were only too
    /// far away, [`SitesError::NoUsableRows`] otherwise.
    pub fn require_sites(&self) -> Result<(), SitesError> {
        if !self.sites.is_empty() {
            return Ok(());
        }
        let outside = self
            .skips
            .iter()
            .filter(|s| s.reason == SkipReason::OutsideRadius)
            .count();
        if outside > 0 {
            Err(SitesError::NothingInArea {
                file: self.file.clone(),
                radius_km: self.filter.radius_m / 1000.0,
                near_lat_deg: self.filter.near_lat_deg,
                near_lon_deg: self.filter.near_lon_deg,
                outside,
                summary: self.summary().to_string(),
            })
        } else {
            Err(SitesError::NoUsableRows {
                file: self.file.clone(),
                rows: self.rows,
                summary: self.summary().to_string(),
            })
        }
    }
}

impl RunwayEndSite {
    /// The bearing between the two ends when the data's heading differs from
    /// it by more than [`HEADING_MISMATCH_DEG`].
    pub fn heading_mismatch(&self) -> Option<f64> {
        let ends_deg = self.ends_bearing_deg?;
        let diff_deg = (self.heading_deg - ends_deg + 180.0).rem_euclid(360.0) - 180.0;
        (self.heading_from == HeadingFrom::Data && diff_deg.abs() > HEADING_MISMATCH_DEG)
            .then_some(ends_deg)
    }
}

/// One end of a runway row as read.
struct EndData {
    ident: String,
    lat_deg: Option<f64>,
    lon_deg: Option<f64>,
    elevation_ft: Option<f64>,
    heading_deg: Option<f64>,
    displaced_ft: Option<f64>,
}

impl EndData {
    fn read(h: &Header, rec: &Record, end: End) -> Result<Self, SkipReason> {
        let c = end.columns();
        Ok(Self {
            ident: h.text(rec, c.ident).to_string(),
            lat_deg: h.number_in(rec, c.lat, -90.0, 90.0, "must be −90…90°")?,
            lon_deg: h.number_in(rec, c.lon, -180.0, 180.0, "must be −180…180°")?,
            elevation_ft: h.number(rec, c.elevation)?,
            heading_deg: h.number_in(rec, c.heading, -360.0, 360.0, "must be −360…360°")?,
            displaced_ft: h.number_in(
                rec,
                c.displaced,
                0.0,
                f64::INFINITY,
                "must not be negative",
            )?,
        })
    }

    fn position(&self) -> Option<(f64, f64)> {
        self.lat_deg.zip(self.lon_deg)
    }

    /// An end "exists" when it has an ident or any coordinate; OurAirports
    /// leaves the whole he part empty for helipads and one-way strips.
    fn exists(&self) -> bool {
        !self.ident.is_empty() || self.lat_deg.is_some() || self.lon_deg.is_some()
    }
}

#[derive(Clone, Copy)]
enum End {
    Low,
    High,
}

struct EndColumns {
    ident: &'static str,
    lat: &'static str,
    lon: &'static str,
    elevation: &'static str,
    heading: &'static str,
    displaced: &'static str,
}

impl End {
    fn columns(self) -> EndColumns {
        match self {
            End::Low => EndColumns {
                ident: "le_ident",
                lat: "le_latitude_deg",
                lon: "le_longitude_deg",
                elevation: "le_elevation_ft",
                heading: "le_heading_degT",
                displaced: "le_displaced_threshold_ft",
            },
            End::High => EndColumns {
                ident: "he_ident",
                lat: "he_latitude_deg",
                lon: "he_longitude_deg",
                elevation: "he_elevation_ft",
                heading: "he_heading_degT",
                displaced: "he_displaced_threshold_ft",
            },
        }
    }
}

/// True bearing from one point to another, degrees in [0, 360): the
/// direction of the second point in the first's WGS-84 tangent plane (for
/// the few km of a runway this is the geodesic's azimuth to 10⁻⁴°).
pub fn bearing_deg(from_lat_deg: f64, from_lon_deg: f64, to_lat_deg: f64, to_lon_deg: f64) -> f64 {
    let frame = LocalFrame::new(Geodetic::from_deg(from_lat_deg, from_lon_deg, 0.0));
    let ned_m = frame.ned_from_geodetic(&Geodetic::from_deg(to_lat_deg, to_lon_deg, 0.0));
    ned_m.y.atan2(ned_m.x).to_degrees().rem_euclid(360.0)
}

/// The point `distance_m` from a point along the true `heading_deg`, on the
/// WGS-84 tangent plane of the start (exact to millimetres over the ≤ 1 km
/// of a displaced threshold).
pub fn moved_along_deg(
    lat_deg: f64,
    lon_deg: f64,
    heading_deg: f64,
    distance_m: f64,
) -> (f64, f64) {
    if distance_m == 0.0 {
        return (lat_deg, lon_deg);
    }
    let frame = LocalFrame::new(Geodetic::from_deg(lat_deg, lon_deg, 0.0));
    let (sin_h, cos_h) = heading_deg.to_radians().sin_cos();
    let g = frame.geodetic_from_local(&LocalPosition {
        north_m: distance_m * cos_h,
        east_m: distance_m * sin_h,
        height_m: 0.0,
    });
    (g.lat_deg(), g.lon_deg())
}

/// Reads OurAirports' runways.csv and turns every usable runway end into a
/// site, see the module docs; `file` names the file in messages.
///
/// Checks, in order: the row reads (field count, numbers); the row lies in
/// the area (one of its ends, or the airport when neither end has
/// coordinates; a row placed by neither "cannot be placed"); airport and
/// runway open; surface accepted; length and width given. Then, per end:
/// coordinates, heading (else the bearing to the other end, else the other
/// end's heading + 180°), elevation (else the other end's, else the
/// airport's), displacement, usable length, distance of the landing
/// threshold, the sites format's limits.
///
/// # Errors
/// An empty file or a header without one of the columns used. Bad rows do
/// not fail the call: they are in [`Extraction::skips`] with their line.
pub fn extract_sites(
    text: &str,
    file: &str,
    airports: Option<&Airports>,
    filter: &Filter,
) -> Result<Extraction, SitesError> {
    let mut records = parse_csv(text).into_iter();
    let h = Header::read(&mut records, file, RUNWAY_COLUMNS, "runways.csv")?;
    let mut out = Extraction {
        file: file.to_string(),
        rows: 0,
        sites: Vec::new(),
        skips: Vec::new(),
        filter: filter.clone(),
    };
    let mut names = HashSet::new();
    for r in records {
        out.rows += 1;
        let rec = match r {
            Ok(rec) => rec,
            Err(bad) => {
                out.skips.push(Skip {
                    line: bad.line,
                    scope: Scope::Row,
                    what: String::new(),
                    reason: SkipReason::Malformed(bad.message),
                });
                continue;
            }
        };
        let ends = runway_row(&h, &rec, airports, filter);
        match ends {
            Err((what, reason)) => out.skips.push(Skip {
                line: rec.line,
                scope: Scope::Row,
                what,
                reason,
            }),
            Ok(ends) => {
                for end in ends {
                    match end {
                        Ok(mut site) => {
                            if !names.insert(site.name.clone()) {
                                // Two rows (or both ends of one, like
                                // "H1"/"H1") with the same idents.
                                let base = std::mem::take(&mut site.name);
                                site.name = format!("{base} (line {})", site.line);
                                let mut n = 2;
                                while !names.insert(site.name.clone()) {
                                    site.name = format!("{base} (line {}, {n})", site.line);
                                    n += 1;
                                }
                            }
                            out.sites.push(site);
                        }
                        Err((what, reason)) => out.skips.push(Skip {
                            line: rec.line,
                            scope: Scope::End,
                            what,
                            reason,
                        }),
                    }
                }
            }
        }
    }
    Ok(out)
}

type EndResult = Result<RunwayEndSite, (String, SkipReason)>;

/// One row: `Err` when the whole row is skipped, else a result per end.
fn runway_row(
    h: &Header,
    rec: &Record,
    airports: Option<&Airports>,
    filter: &Filter,
) -> Result<Vec<EndResult>, (String, SkipReason)> {
    let ident = h.text(rec, "airport_ident").to_string();
    let runway = match (h.text(rec, "le_ident"), h.text(rec, "he_ident")) {
        ("", he) => he.to_string(),
        (le, "") => le.to_string(),
        (le, he) => format!("{le}/{he}"),
    };
    let row_name = format!("{ident} {runway}").trim().to_string();
    let fail = |reason| (row_name.clone(), reason);
    h.check_len(rec).map_err(fail)?;
    if ident.is_empty() {
        return Err(fail(SkipReason::MissingField("airport_ident")));
    }
    let le = EndData::read(h, rec, End::Low).map_err(fail)?;
    let he = EndData::read(h, rec, End::High).map_err(fail)?;
    let length_ft = h
        .number_in(rec, "length_ft", 0.0, f64::INFINITY, "must not be negative")
        .map_err(fail)?;
    let width_ft = h
        .number_in(rec, "width_ft", 0.0, f64::INFINITY, "must not be negative")
        .map_err(fail)?;
    let closed = h.flag(rec, "closed").map_err(fail)?;
    let surface = h.text(rec, "surface").to_string();
    let airport = airports.and_then(|a| a.by_ident.get(&ident));

    // Far away or nowhere: that first, whatever else is wrong with the row,
    // so that the summary tells what lies in the area.
    let points: Vec<(f64, f64)> = match (le.position(), he.position()) {
        (None, None) => airport
            .and_then(|a| a.lat_deg.zip(a.lon_deg))
            .into_iter()
            .collect(),
        (le_p, he_p) => le_p.into_iter().chain(he_p).collect(),
    };
    if points.is_empty() {
        return Err(fail(SkipReason::NotPlaced));
    }
    if !points.iter().any(|&(lat, lon)| filter.contains(lat, lon)) {
        return Err(fail(SkipReason::OutsideRadius));
    }

    if airport.is_some_and(|a| a.closed) {
        return Err(fail(SkipReason::ClosedAirport));
    }
    if closed {
        return Err(fail(SkipReason::ClosedRunway));
    }
    filter
        .surfaces
        .check(&surface)
        .map_err(|why| fail(SkipReason::Surface(why)))?;
    let length_m = length_ft.ok_or_else(|| fail(SkipReason::MissingField("length_ft")))? * FT_TO_M;
    let width_m = width_ft.ok_or_else(|| fail(SkipReason::MissingField("width_ft")))? * FT_TO_M;

    let mut results = Vec::with_capacity(2);
    for (this, other, end) in [(&le, &he, End::Low), (&he, &le, End::High)] {
        if !this.exists() {
            continue;
        }
        let ctx = EndContext {
            ident: &ident,
            runway: &runway,
            surface: &surface,
            line: rec.line,
            length_m,
            width_m,
            airport,
            filter,
        };
        results.push(runway_end(&ctx, this, other, end));
    }
    Ok(results)
}

/// What every end of one row shares.
struct EndContext<'a> {
    ident: &'a str,
    runway: &'a str,
    surface: &'a str,
    line: usize,
    length_m: f64,
    width_m: f64,
    airport: Option<&'a Airport>,
    filter: &'a Filter,
}

fn runway_end(ctx: &EndContext<'_>, this: &EndData, other: &EndData, end: End) -> EndResult {
    let name = if this.ident.is_empty() {
        format!("{} {}", ctx.ident, end.columns().ident)
    } else {
        format!("{} {}", ctx.ident, this.ident)
    };
    let fail = |reason| (name.clone(), reason);
    let (lat_deg, lon_deg) = this
        .position()
        .ok_or_else(|| fail(SkipReason::NoCoordinates))?;
    let ends_bearing_deg = other
        .position()
        .filter(|&p| p != (lat_deg, lon_deg))
        .map(|(olat, olon)| bearing_deg(lat_deg, lon_deg, olat, olon));
    let (heading_deg, heading_from) = match (this.heading_deg, ends_bearing_deg, other.heading_deg)
    {
        (Some(h), _, _) => (h.rem_euclid(360.0), HeadingFrom::Data),
        (None, Some(b), _) => (b, HeadingFrom::Ends),
        (None, None, Some(h)) => ((h + 180.0).rem_euclid(360.0), HeadingFrom::OtherEnd),
        (None, None, None) => return Err(fail(SkipReason::NoHeading)),
    };
    let airport_ft = ctx.airport.and_then(|a| a.elevation_ft);
    let (elevation_ft, elevation_from) = match (this.elevation_ft, other.elevation_ft, airport_ft) {
        (Some(e), _, _) => (e, ElevationFrom::RunwayEnd),
        (None, Some(e), _) => (e, ElevationFrom::OtherEnd),
        (None, None, Some(e)) => (e, ElevationFrom::Airport),
        (None, None, None) => return Err(fail(SkipReason::NoElevation)),
    };
    let displaced_m = this.displaced_ft.unwrap_or(0.0) * FT_TO_M;
    if displaced_m >= ctx.length_m {
        return Err(fail(SkipReason::DisplacedPastEnd {
            displaced_m,
            length_m: ctx.length_m,
        }));
    }
    let usable_m = ctx.length_m - displaced_m;
    if usable_m < ctx.filter.min_length_m {
        return Err(fail(SkipReason::TooShort {
            usable_m,
            min_m: ctx.filter.min_length_m,
        }));
    }
    let (lat_deg, lon_deg) = moved_along_deg(lat_deg, lon_deg, heading_deg, displaced_m);
    let distance_m = ctx.filter.distance_m(lat_deg, lon_deg);
    if distance_m > ctx.filter.radius_m {
        return Err(fail(SkipReason::OutsideRadius));
    }
    let alt_m = elevation_ft * FT_TO_M;
    for (what, v_m, min_m, max_m) in [
        ("length", usable_m, MASC_MIN_LENGTH_M, MASC_MAX_LENGTH_M),
        ("width", ctx.width_m, MASC_MIN_WIDTH_M, MASC_MAX_WIDTH_M),
        ("elevation", alt_m, MASC_MIN_ALT_M, MASC_MAX_ALT_M),
    ] {
        if !(min_m..=max_m).contains(&v_m) {
            return Err(fail(SkipReason::OutsideMascLimits(format!(
                "{what} {v_m:.1} m outside the sites format's {min_m}–{max_m} m"
            ))));
        }
    }
    Ok(RunwayEndSite {
        name: name.clone(),
        airport_ident: ctx.ident.to_string(),
        airport_name: ctx
            .airport
            .map(|a| a.name.clone())
            .filter(|n| !n.is_empty()),
        runway: ctx.runway.to_string(),
        surface: ctx.surface.to_string(),
        line: ctx.line,
        lat_deg,
        lon_deg,
        alt_m,
        elevation_from,
        heading_deg,
        heading_from,
        ends_bearing_deg,
        displaced_m,
        length_m: usable_m,
        width_m: ctx.width_m,
        distance_m,
    })
}

// ---------------------------------------------------------------------------
// Output

/// Where the data came from, for the header comment.
#[derive(Debug, Clone)]
pub struct Provenance {
    pub runways_file: String,
    pub airports_file: Option<String>,
    /// "2025-06-01T12:00:00Z", see [`format_utc`].
    pub generated_utc: String,
}

/// A TOML basic string.
fn toml_string(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\t' => out.push_str("\\t"),
            c if c.is_control() => out.push_str(&format!("\\u{:04X}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// Text safe inside a TOML comment (no line ends or control characters).
fn comment_text(s: &str) -> String {
    s.chars()
        .map(|c| if c.is_control() { ' ' } else { c })
        .collect()
}

/// The sites file: a header comment saying where it came from, then one
/// commented `[[site]]` per runway end.
pub fn render_toml(ex: &Extraction, from: &Provenance) -> String {
    let f = &ex.filter;
    let mut s = String::new();
    let mut line = |text: &str| {
        s.push_str(text);
        s.push('\n');
    };
    line("# Candidate landing sites for `masc run --sites`, written by `masc sites`.");
    line("#");
    line("# Source: OurAirports (https://ourairports.com/data/), public-domain data");
    line("# collected by volunteers. It may be wrong, incomplete or out of date: check");
    line("# every site against current official publications before flight.");
    line(&format!(
        "#   runways: {}",
        comment_text(&from.runways_file)
    ));
    match &from.airports_file {
        Some(a) => line(&format!("#   airports: {}", comment_text(a))),
        None => line("#   airports: none given (no airport names, elevations or positions)"),
    }
    line(&format!(
        "# Filter: landing thresholds within {} km (great-circle, mean sphere) of {}, {};",
        f.radius_m / 1000.0,
        f.near_lat_deg,
        f.near_lon_deg
    ));
    line(&format!(
        "#   length available for landing at least {} m; surfaces: {}.",
        f.min_length_m.max(MASC_MIN_LENGTH_M),
        f.surfaces.describe()
    ));
    line(&format!("# Generated: {} (UTC).", from.generated_utc));
    line(&format!(
        "# {} sites from {} rows; skipped: {}.",
        ex.sites.len(),
        ex.rows,
        ex.summary()
    ));
    line("#");
    line("# One site per runway end: lat_deg/lon_deg is the landing threshold (moved");
    line("# along the landing direction by the displaced threshold), alt_m its");
    line("# elevation AMSL, runway_heading_deg the true direction of landing,");
    line("# length_m the length available for landing. The opposite direction is the");
    line("# other end's own site, hence reciprocal = false.");
    for site in &ex.sites {
        line("");
        line("[[site]]");
        let airport = match &site.airport_name {
            Some(n) => format!(
                "{} ({})",
                comment_text(n),
                comment_text(&site.airport_ident)
            ),
            None => comment_text(&site.airport_ident),
        };
        line(&format!(
            "# {airport}, runway {}, surface {:?}; {} line {}; {:.1} km from the --near point.",
            comment_text(&site.runway),
            comment_text(&site.surface),
            comment_text(&from.runways_file),
            site.line,
            site.distance_m / 1000.0
        ));
        let heading = match (site.heading_from, site.heading_mismatch()) {
            (HeadingFrom::Data, None) => "heading from the data".to_string(),
            (HeadingFrom::Data, Some(ends_deg)) => format!(
                "heading from the data, though the two ends' coordinates give {ends_deg:.1}°"
            ),
            (HeadingFrom::Ends, _) => "heading computed from the two ends' coordinates".to_string(),
            (HeadingFrom::OtherEnd, _) => {
                "heading: the other end's + 180° (this end has none, the other no coordinates)"
                    .to_string()
            }
        };
        let elevation = match site.elevation_from {
            ElevationFrom::RunwayEnd => "elevation of the runway end",
            ElevationFrom::OtherEnd => "elevation of the other end (this end has none)",
            ElevationFrom::Airport => "elevation of the airport (neither end has one)",
        };
        let displaced = if site.displaced_m > 0.0 {
            format!(
                "threshold displaced {:.0} m ({:.0} ft)",
                site.displaced_m,
                site.displaced_m / FT_TO_M
            )
        } else {
            "threshold not displaced".to_string()
        };
        line(&format!("# {displaced}; {heading}; {elevation}."));
        line(&format!("name = {}", toml_string(&site.name)));
        line(&format!("lat_deg = {:.7}", site.lat_deg));
        line(&format!("lon_deg = {:.7}", site.lon_deg));
        line(&format!("alt_m = {:.1}", site.alt_m));
        line(&format!("runway_heading_deg = {:.2}", site.heading_deg));
        line(&format!("length_m = {:.1}", site.length_m));
        line(&format!("width_m = {:.1}", site.width_m));
        line("reciprocal = false");
    }
    s
}

/// Seconds since the Unix epoch as `YYYY-MM-DDTHH:MM:SSZ` (proleptic
/// Gregorian calendar, UTC).
pub fn format_utc(unix_s: u64) -> String {
    let days = (unix_s / 86_400) as i64;
    let secs = unix_s % 86_400;
    let (y, m, d) = civil_from_days(days);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        secs / 3600,
        secs / 60 % 60,
        secs % 60
    )
}

/// Calendar date of a day count since 1970-01-01. The Gregorian calendar
/// repeats every 400 years (146 097 days); counting years from March makes
/// the leap day the last day of the year, so month lengths follow the fixed
/// pattern 31 30 31 30 31 31 30 31 30 31 31 28/29 and the month of a day of
/// the year is (5·doy + 2) / 153 (the linear fit of that pattern).
fn civil_from_days(days: i64) -> (i64, u32, u32) {
    // Shift the origin to 0000-03-01, the start of a 400-year era.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    // Day of the era, 0..=146096.
    let doe = z.rem_euclid(146_097);
    // Years of the era: 365 days each, plus a leap day every 4 years, minus
    // one every 100, plus one every 400.
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100); // day of the March year
    let mp = (5 * doy + 2) / 153; // month from March, 0..=11
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = (if mp < 10 { mp + 3 } else { mp - 9 }) as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &str = "\"id\",\"airport_ident\",\"length_ft\",\"width_ft\",\"surface\",\"closed\",\"le_ident\",\"le_latitude_deg\",\"le_longitude_deg\",\"le_elevation_ft\",\"le_heading_degT\",\"le_displaced_threshold_ft\",\"he_ident\",\"he_latitude_deg\",\"he_longitude_deg\",\"he_elevation_ft\",\"he_heading_degT\",\"he_displaced_threshold_ft\"";

    fn world() -> Filter {
        Filter::from_cli("0,0", MAX_RADIUS_KM, None, None).unwrap()
    }

    fn provenance() -> Provenance {
        Provenance {
            runways_file: "t.csv".to_string(),
            airports_file: None,
            generated_utc: format_utc(0),
        }
    }

    fn extract(rows: &str, airports: Option<&Airports>, filter: &Filter) -> Extraction {
        extract_sites(&format!("{HEADER}\n{rows}"), "t.csv", airports, filter).unwrap()
    }

    #[test]
    fn csv_quotes_commas_doubled_quotes_and_line_ends() {
        // Given fields with commas, doubled quotes, an embedded line end and CRLF.
        let recs = parse_csv("a,\"b,c\",\"say \"\"hi\"\"\"\r\n\"two\nlines\",,x\n\n3,4,5");
        let recs: Vec<Record> = recs.into_iter().map(Result::unwrap).collect();
        // Then each record keeps its fields and the line it starts on.
        assert_eq!(recs[0].fields, ["a", "b,c", "say \"hi\""]);
        assert_eq!(recs[0].line, 1);
        assert_eq!(recs[1].fields, ["two\nlines", "", "x"]);
        assert_eq!(recs[1].line, 2);
        // The blank line 4 is skipped; the last record has no line end.
        assert_eq!(recs[2].fields, ["3", "4", "5"]);
        assert_eq!(recs[2].line, 5);
        assert_eq!(recs.len(), 3);
    }

    #[test]
    fn csv_bad_quoting_is_reported_and_reading_resumes() {
        let recs = parse_csv("h1,h2\n\"a\"b,c\nd,e\n\"never closed,f\n");
        assert_eq!(recs[0].as_ref().unwrap().fields, ["h1", "h2"]);
        let bad = recs[1].as_ref().unwrap_err();
        assert_eq!(bad.line, 2);
        assert!(bad.message.contains("after its closing quote"), "{bad:?}");
        assert_eq!(recs[2].as_ref().unwrap().fields, ["d", "e"]);
        assert_eq!(recs[2].as_ref().unwrap().line, 3);
        let bad = recs[3].as_ref().unwrap_err();
        assert_eq!(bad.line, 4);
        assert!(bad.message.contains("never closes"), "{bad:?}");
        assert_eq!(recs.len(), 4);
    }

    #[test]
    fn an_unclosed_quote_mid_file_does_not_swallow_the_rows_after_it() {
        // Given OurAirports-style quoting with a quote left open on line 3:
        // read on, it would close on line 4's first quote.
        let text = "\"id\",\"ident\",\"n\"\n1,\"A\",\"x\"\n2,\"B,y\n3,\"C\",\"z\"\n4,\"D\",\"w\"\n";
        let recs = parse_csv(text);
        // Then line 3 is reported, and every row after it is read on its own.
        assert_eq!(recs.len(), 5);
        let bad = recs[2].as_ref().unwrap_err();
        assert_eq!(bad.line, 3);
        assert!(bad
            .message
            .starts_with("field 2 opens a quote that does not close on its line"));
        let good: Vec<(usize, &str)> = recs
            .iter()
            .filter_map(|r| r.as_ref().ok())
            .map(|r| (r.line, r.fields[1].as_str()))
            .collect();
        assert_eq!(good, [(1, "ident"), (2, "A"), (4, "C"), (5, "D")]);
        // And a record whose quotes span lines well-formed but with the
        // wrong number of fields is also reported, the lines after it read.
        let recs = parse_csv("a,b\n\"x\ny\",2,3\nc,d\n\"p\nq\",r\n");
        assert_eq!(recs[1].as_ref().unwrap_err().line, 2);
        assert_eq!(recs[2].as_ref().unwrap().fields, ["y\"", "2", "3"]);
        assert_eq!(recs[3].as_ref().unwrap().fields, ["c", "d"]);
        assert_eq!(recs[4].as_ref().unwrap().fields, ["p\nq", "r"]);
        assert_eq!(recs[4].as_ref().unwrap().line, 5);
        assert_eq!(recs.len(), 5);
    }

    #[test]
    fn surfaces_match_words_by_prefix_case_insensitively() {
        let d = SurfaceSet::Default;
        for ok in [
            "ASP",
            "ASPH-G",
            "Asphalt",
            "CON",
            "Concrete - Grooved",
            "concrete",
            "PEM",
            "TURF-F",
            "Turf/Dirt",
            "GRS",
            "GRASS",
            "GRVL",
            "GRAVEL-F",
            "Brown clay gravel",
            "DIRT-P",
            "GRE",
        ] {
            assert!(d.check(ok).is_ok(), "{ok}");
        }
        for refused in ["WATER", "water", "", "MATS", "SNOW", "UNK"] {
            assert!(d.check(refused).is_err(), "{refused}");
        }
        // A list replaces the default; water stays refused even with `*`.
        let only_turf = SurfaceSet::parse("turf").unwrap();
        assert!(only_turf.check("TURF-G").is_ok());
        assert!(only_turf.check("ASP").is_err());
        assert_eq!(SurfaceSet::parse(" * ").unwrap(), SurfaceSet::Any);
        assert!(SurfaceSet::Any.check("").is_ok());
        assert!(SurfaceSet::Any.check("WATER-E").is_err());
        assert!(SurfaceSet::parse("").is_err());
        assert!(SurfaceSet::parse("AS-P").is_err());
    }

    #[test]
    fn near_radius_and_lengths_are_validated() {
        assert!(Filter::from_cli("40.7,-74", 30.0, Some(800.0), Some("ASP")).is_ok());
        for near in ["40.7", "x,1", "91,0", "0,181", "0,"] {
            assert!(
                matches!(
                    Filter::from_cli(near, 30.0, None, None),
                    Err(SitesError::BadNear { .. })
                ),
                "{near}"
            );
        }
        assert!(matches!(
            Filter::from_cli("0,0", 0.0, None, None),
            Err(SitesError::BadRadius(_))
        ));
        assert!(matches!(
            Filter::from_cli("0,0", f64::NAN, None, None),
            Err(SitesError::BadRadius(_))
        ));
        assert!(matches!(
            Filter::from_cli("0,0", 10.0, Some(-1.0), None),
            Err(SitesError::BadMinLength(_))
        ));
    }

    #[test]
    fn great_circle_matches_known_distances() {
        // A quarter meridian of the mean sphere, and one degree of longitude
        // at 60° (half a degree of the equator's).
        let quarter = great_circle_m(0.0, 0.0, 90.0, 0.0);
        assert!((quarter - EARTH_MEAN_RADIUS_M * std::f64::consts::FRAC_PI_2).abs() < 1e-6);
        let d = great_circle_m(60.0, 10.0, 60.0, 11.0);
        let expected = EARTH_MEAN_RADIUS_M * 1f64.to_radians() * 0.5;
        assert!((d - expected).abs() < 1.0, "{d} vs {expected}");
    }

    #[test]
    fn displacement_and_bearing_are_consistent() {
        // Given a point moved 800 m along 37°, then the bearing back to the
        // start is 217° plus the meridians' convergence Δλ·sin φ (0.0037°
        // here), and the distance 800 m (sphere vs WGS-84 < 0.5 %).
        let (lat, lon) = moved_along_deg(40.62, -73.78, 37.0, 800.0);
        let back = bearing_deg(lat, lon, 40.62, -73.78);
        let convergence_deg = (lon - -73.78) * 40.62f64.to_radians().sin();
        assert!(
            (back - 217.0 - convergence_deg).abs() < 1e-4,
            "{back} vs 217 + {convergence_deg}"
        );
        let d = great_circle_m(40.62, -73.78, lat, lon);
        assert!((d - 800.0).abs() < 4.0, "{d}");
        assert_eq!(moved_along_deg(1.0, 2.0, 90.0, 0.0), (1.0, 2.0));
    }

    #[test]
    fn a_runway_gives_one_site_per_end_with_its_own_displacement() {
        // Given a 1000 ft × 100 ft runway with a 200 ft displaced he threshold.
        let ex = extract(
            "1,XA,1000,100,ASP,0,09,10.0,20.0,100,90,,27,10.0,20.0028,110,270,200",
            None,
            &world(),
        );
        assert!(ex.skips.is_empty(), "{:?}", ex.skips);
        let [le, he] = &ex.sites[..] else {
            panic!("{:?}", ex.sites)
        };
        // Then the le end lands east from its own threshold on the whole runway.
        assert_eq!(le.name, "XA 09");
        assert_eq!((le.lat_deg, le.lon_deg), (10.0, 20.0));
        assert!((le.length_m - 304.8).abs() < 1e-9);
        assert!((le.alt_m - 30.48).abs() < 1e-9);
        assert_eq!(le.heading_from, HeadingFrom::Data);
        // And the he end's threshold moved 60.96 m west, its length shortened.
        assert_eq!(he.name, "XA 27");
        assert!((he.length_m - 243.84).abs() < 1e-9);
        assert!((he.displaced_m - 60.96).abs() < 1e-9);
        let moved = great_circle_m(10.0, 20.0028, he.lat_deg, he.lon_deg);
        assert!((moved - 60.96).abs() < 0.3, "{moved}");
        assert!(he.lon_deg < 20.0028 && (he.lat_deg - 10.0).abs() < 1e-7);
        assert!((he.width_m - 30.48).abs() < 1e-9);
    }

    #[test]
    fn missing_headings_come_from_the_two_ends() {
        // Given a north-south runway without headings.
        let ex = extract(
            "1,XB,3000,75,TURF,0,18,45.01,7.0,500,,,36,45.0,7.0,500,,",
            None,
            &world(),
        );
        let [n, s] = &ex.sites[..] else {
            panic!("{:?}", ex.skips)
        };
        assert_eq!(n.heading_from, HeadingFrom::Ends);
        assert!((n.heading_deg - 180.0).abs() < 1e-6, "{}", n.heading_deg);
        assert!(s.heading_deg < 1e-6 || s.heading_deg > 360.0 - 1e-6);
        // Without the other end's coordinates there is no heading.
        let ex = extract(
            "1,XB,3000,75,TURF,0,18,45.01,7.0,500,,,36,,,500,,",
            None,
            &world(),
        );
        assert!(ex.sites.is_empty());
        assert_eq!(ex.skips[0].reason, SkipReason::NoHeading);
        assert_eq!(ex.skips[1].reason, SkipReason::NoCoordinates);
        assert_eq!((ex.skips[0].line, ex.skips[0].scope), (2, Scope::End));
        assert_eq!(ex.skips[1].what, "XB 36");
    }

    #[test]
    fn elevation_falls_back_to_the_airport_else_the_end_is_skipped() {
        let row = "1,XC,3000,75,ASP,0,04,35.0,-117.0,,50,,22,35.01,-116.99,,230,";
        let ex = extract(row, None, &world());
        assert!(ex.sites.is_empty());
        assert!(ex.skips.iter().all(|s| s.reason == SkipReason::NoElevation));
        assert_eq!(ex.skips.len(), 2);
        let airports = parse_airports(
            "ident,type,name,elevation_ft\nXC,small_airport,\"Field, Test\",1000\n",
            "a.csv",
        )
        .unwrap();
        let ex = extract(row, Some(&airports), &world());
        assert_eq!(ex.sites.len(), 2);
        assert!((ex.sites[0].alt_m - 304.8).abs() < 1e-9);
        assert_eq!(ex.sites[0].elevation_from, ElevationFrom::Airport);
        assert_eq!(ex.sites[0].airport_name.as_deref(), Some("Field, Test"));
    }

    #[test]
    fn an_end_without_heading_or_elevation_takes_the_other_ends() {
        // Given a runway whose le end has no coordinates, and whose he end
        // no heading and no elevation.
        let row = "1,XG,3000,75,ASP,0,07,,,120,250,,25,35.0,-117.0,,,";
        let ex = extract(row, None, &world());
        // Then le cannot be placed, and he lands towards 250° − 180° from
        // its own coordinates at le's 120 ft.
        assert_eq!(ex.skips.len(), 1);
        assert_eq!(ex.skips[0].reason, SkipReason::NoCoordinates);
        let [he] = &ex.sites[..] else {
            panic!("{:?}", ex.sites)
        };
        assert_eq!(he.heading_from, HeadingFrom::OtherEnd);
        assert!((he.heading_deg - 70.0).abs() < 1e-9, "{}", he.heading_deg);
        assert_eq!(he.elevation_from, ElevationFrom::OtherEnd);
        assert!((he.alt_m - 120.0 * FT_TO_M).abs() < 1e-9);
        // And the site's comment says which fallbacks were used.
        let text = render_toml(&ex, &provenance());
        assert!(text.contains("heading: the other end's + 180°"), "{text}");
        assert!(text.contains("elevation of the other end (this end has none)"));
        // And the other end's elevation comes before the airport's.
        let airports = parse_airports(
            "ident,type,name,elevation_ft\nXG,small_airport,G,999\n",
            "a.csv",
        )
        .unwrap();
        let ex = extract(row, Some(&airports), &world());
        assert_eq!(ex.sites[0].elevation_from, ElevationFrom::OtherEnd);
    }

    #[test]
    fn a_data_heading_off_the_ends_bearing_is_kept_and_reported() {
        // Given an east-west runway whose le heading says 100° (10° off the
        // ends' 90°) and whose he heading says 271° (1° off).
        let ex = extract(
            "1,XH,3000,75,ASP,0,09,10.0,20.0,100,100,,27,10.0,20.01,100,271,",
            None,
            &world(),
        );
        // Then both ends keep the data's heading, and only le is reported.
        assert_eq!(ex.sites[0].heading_deg, 100.0);
        assert_eq!(ex.sites[1].heading_deg, 271.0);
        let warnings = ex.warnings();
        assert_eq!(warnings.len(), 1, "{warnings:?}");
        assert!(
            warnings[0].starts_with(
                "line 2: XH 09: heading 100.0° in the data, 90.0° from the two ends' coordinates"
            ),
            "{warnings:?}"
        );
        let text = render_toml(&ex, &provenance());
        assert!(text.contains("heading from the data, though the two ends' coordinates give 90.0°"));
        // And 00CA 04's 50° against its ends' 48.2° (the real row, with an
        // elevation added) is within the tolerance.
        let ex = extract(
            "1,00CA,6000,80,ASPH,0,04,35.349300384521484,-116.89299774169922,3038,50,,\
             22,35.36029815673828,-116.87799835205078,3038,,",
            None,
            &world(),
        );
        let bearing = ex.sites[0].ends_bearing_deg.unwrap();
        assert!((bearing - 48.17).abs() < 0.01, "{bearing}");
        assert!(ex.warnings().is_empty());
    }

    #[test]
    fn a_row_without_any_position_cannot_be_placed() {
        // Given a (closed) runway with no coordinates at either end.
        let row = "1,XK,3000,75,ASP,1,05,,,10,45,,23,,,10,225,";
        let filter = Filter::from_cli("1,1", 100.0, None, None).unwrap();
        // Then without airports.csv it is counted as such, not as closed.
        let ex = extract(row, None, &filter);
        assert_eq!(ex.skips.len(), 1);
        assert_eq!((ex.skips[0].line, ex.skips[0].scope), (2, Scope::Row));
        assert_eq!(ex.summary().to_string(), "1 row: cannot be placed");
        // And an airport position in the area lets its own problems show.
        let airports = parse_airports(
            "ident,type,name,elevation_ft,latitude_deg,longitude_deg\nXK,small_airport,K,10,1,1\n",
            "a.csv",
        )
        .unwrap();
        let ex = extract(row, Some(&airports), &filter);
        assert_eq!(ex.skips[0].reason, SkipReason::ClosedRunway);
    }

    #[test]
    fn closed_bad_and_filtered_rows_are_skipped_with_their_lines() {
        let airports = parse_airports(
            "ident,type,name,elevation_ft,latitude_deg,longitude_deg\n\
             XGONE,closed,Gone,10,1,1\nXFAR,small_airport,Far,10,-45,100\nXFAR,heliport,Again,1,1,1\n",
            "a.csv",
        )
        .unwrap();
        assert_eq!(airports.skips.len(), 1);
        assert_eq!(airports.skips[0].reason, SkipReason::DuplicateAirport);
        assert_eq!(airports.skips[0].line, 4);
        let filter = Filter::from_cli("1,1", 100.0, Some(500.0), None).unwrap();
        let rows = [
            "1,XD,3000,75,ASP,1,05,1.0,1.0,10,45,,23,1.01,1.01,10,225,", // 2 closed
            "2,XD,3000,75,ASP,0,05,1.0,1.0,10,45",                       // 3 short
            "3,XD,3000,75,ASP,0,05,1.0x,1.0,10,45,,23,1.01,1.01,10,225,", // 4 number
            "4,XD,,75,ASP,0,05,1.0,1.0,10,45,,23,1.01,1.01,10,225,",     // 5 no length
            "5,XD,3000,75,WATER,0,05,1.0,1.0,10,45,,23,1.01,1.01,10,225,", // 6 water
            "6,XD,1000,75,ASP,0,05,1.0,1.0,10,45,,23,1.01,1.01,10,225,", // 7 < 500 m
            "7,XD,3000,75,ASP,0,05,5.0,5.0,10,45,,23,5.01,5.01,10,225,", // 8 far away
            "8,XGONE,3000,75,ASP,0,05,1.0,1.0,10,45,,23,1.01,1.01,10,225,", // 9 closed airport
            "9,XFAR,3000,75,ASP,1,H1,,,,,,,,,,,",                        // 10 far by airport
            "10,XD,3000,75,ASP,0,05,1.0,1.0,10,45,2000,23,1.01,1.01,10,225,", // 11 ok + he
        ];
        let ex = extract(&rows.join("\n"), Some(&airports), &filter);
        let got: Vec<(usize, &str)> = ex.skips.iter().map(|s| (s.line, s.reason.kind())).collect();
        assert_eq!(
            got,
            [
                (2, "closed runway"),
                (3, "malformed row"),
                (4, "unparsable value"),
                (5, "missing field"),
                (6, "surface not accepted"),
                (7, "shorter than --min-length-m"),
                (7, "shorter than --min-length-m"),
                (8, "outside --radius-km"),
                (9, "closed airport"),
                (10, "outside --radius-km"),
                (11, "shorter than --min-length-m"),
            ]
        );
        assert_eq!(ex.skips[0].what, "XD 05/23");
        assert_eq!(
            ex.skips[0].to_string(),
            "line 2: XD 05/23: closed runway (closed = 1)"
        );
        assert_eq!(ex.rows, 10);
        assert_eq!(ex.sites.len(), 1);
        assert_eq!(ex.sites[0].name, "XD 23");
        let summary = ex.summary().to_string();
        assert!(summary.contains("1 row: closed runway"), "{summary}");
        assert!(
            summary.contains("3 runway ends: shorter than --min-length-m"),
            "{summary}"
        );
        assert!(ex.require_sites().is_ok());
    }

    #[test]
    fn no_usable_row_is_an_error_that_says_why() {
        let ex = extract(
            "1,XE,3000,75,ASP,1,05,1.0,1.0,10,45,,23,1.01,1.01,10,225,",
            None,
            &world(),
        );
        let e = ex.require_sites().unwrap_err();
        assert!(matches!(e, SitesError::NoUsableRows { rows: 1, .. }), "{e}");
        assert!(e.to_string().contains("closed runway"), "{e}");
        // Usable but too far: the error says so.
        let filter = Filter::from_cli("50,50", 10.0, None, None).unwrap();
        let ex = extract(
            "1,XE,3000,75,ASP,0,05,1.0,1.0,10,45,,23,1.01,1.01,10,225,",
            None,
            &filter,
        );
        let e = ex.require_sites().unwrap_err();
        assert!(matches!(e, SitesError::NothingInArea { .. }), "{e}");
        // A header only, or a header without a needed column.
        let e = extract_sites(HEADER, "t.csv", None, &world())
            .unwrap()
            .require_sites()
            .unwrap_err();
        assert!(matches!(e, SitesError::NoUsableRows { rows: 0, .. }), "{e}");
        let e = extract_sites("id,airport_ident\n1,X\n", "t.csv", None, &world()).unwrap_err();
        assert!(
            matches!(
                e,
                SitesError::MissingColumn {
                    column: "length_ft",
                    ..
                }
            ),
            "{e}"
        );
        assert!(matches!(
            extract_sites("", "t.csv", None, &world()),
            Err(SitesError::Empty { .. })
        ));
    }

    #[test]
    fn duplicate_names_are_made_unique() {
        let ex = extract(
            "1,XF,3000,75,ASP,0,09,1.0,1.0,10,90,,27,1.0,1.01,10,270,\n\
             2,XF,3000,75,ASP,0,09,1.1,1.0,10,90,,27,1.1,1.01,10,270,",
            None,
            &world(),
        );
        let names: Vec<&str> = ex.sites.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(
            names,
            ["XF 09", "XF 27", "XF 09 (line 3)", "XF 27 (line 3)"]
        );
    }

    #[test]
    fn toml_strings_are_escaped() {
        assert_eq!(toml_string("a\"b\\c\nd"), "\"a\\\"b\\\\c\\nd\"");
        assert_eq!(comment_text("x\ny"), "x y");
    }

    #[test]
    fn utc_dates_of_known_instants() {
        assert_eq!(format_utc(0), "1970-01-01T00:00:00Z");
        // The leap day of a year divisible by 400, and the day after.
        assert_eq!(format_utc(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(format_utc(951_868_800), "2000-03-01T00:00:00Z");
        assert_eq!(format_utc(1_700_000_000), "2023-11-14T22:13:20Z");
        assert_eq!(format_utc(4_107_542_399), "2100-02-28T23:59:59Z");
        assert_eq!(format_utc(4_107_542_400), "2100-03-01T00:00:00Z");
    }
}
