//! Garment catalogues: the manifest (`catalogue.toml`) a content team ships
//! with a set of `.garment` files, naming for each file its display name,
//! its place in the garment selector and its content digest.
//!
//! This module owns the manifest's format (docs/garment-catalogue.md):
//! parsing with every problem reported as `FILE:LINE:COL: what`, writing,
//! the whole-file digest, and the display order the daemon derives from an
//! installed catalogue. Installing a catalogue into a garments folder is
//! [`super::sync`]. Parsing never panics and bounds what it reads.
//!
//! # The digest
//! The garment format has checksums of its parts (header, section table,
//! sections, each frame's pixels) and a build identifier (`garment_id`),
//! but no digest of the whole file: the identifier leaves the display name
//! out, and the header checksum only says the header is intact. The
//! catalogue therefore uses XXH3-128 of every byte of the file, written
//! `xxh3-128:` and 32 lowercase hex digits. XXH3 is already the format's
//! checksum; the digest finds damage and mix-ups in transit, it does not
//! authenticate (whoever can write the files can write the manifest too).

use std::path::{Path, PathBuf};

use xxhash_rust::xxh3::Xxh3;

use super::DbError;
use super::format::DISPLAY_NAME_LEN;
use crate::util::toml_span::{line_col, span_of};

/// The manifest's name in a catalogue folder.
pub const MANIFEST: &str = "catalogue.toml";
/// The installed manifest's name in a garments folder (hidden: never a
/// garment, and the record of what a sync installed).
pub const INSTALLED: &str = ".catalogue.toml";
/// Largest manifest read (bytes).
pub const MAX_MANIFEST_BYTES: u64 = 1 << 20;
/// Most garments one catalogue lists, and most garments the daemon offers
/// (the configuration's `MAX_GARMENTS`).
pub const MAX_ENTRIES: usize = 256;
/// How a digest is written before its hex digits.
pub const DIGEST_PREFIX: &str = "xxh3-128:";

/// A manifest that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum CatalogueError {
    #[error("{}: read", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}:{line}:{col}: {what}", path.display())]
    Invalid {
        path: PathBuf,
        line: usize,
        col: usize,
        what: String,
    },
}

/// One garment of a catalogue.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Entry {
    /// File name in the catalogue folder and the garments folder.
    pub file: String,
    /// Name shown to shoppers.
    pub display_name: String,
    /// Place in the garment selector: smaller first.
    pub order: i64,
    /// XXH3-128 of the whole file.
    pub digest: u128,
}

/// A parsed, checked manifest: entries sorted by `order` (all distinct),
/// file names distinct and plain (see [`is_garment_file_name`]).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Catalogue {
    pub entries: Vec<Entry>,
}

#[derive(serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
struct RawCatalogue {
    #[serde(default)]
    garment: Vec<RawEntry>,
}

#[derive(serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
struct RawEntry {
    file: String,
    display_name: String,
    order: i64,
    digest: String,
}

/// True for a name the catalogue may list: a `.garment` file directly in
/// the folder (no `/`), not hidden (hidden names are installs in
/// progress), no control characters, at most 255 bytes.
pub fn is_garment_file_name(name: &str) -> bool {
    name.len() <= 255
        && name.len() > ".garment".len()
        && name.ends_with(".garment")
        && !name.starts_with('.')
        && !name.contains('/')
        && !name.chars().any(char::is_control)
}

/// `xxh3-128:` and 32 hex digits.
pub fn format_digest(d: u128) -> String {
    format!("{DIGEST_PREFIX}{d:032x}")
}

/// The value of a digest string, when it is one.
pub fn parse_digest(s: &str) -> Option<u128> {
    let hex = s.strip_prefix(DIGEST_PREFIX)?;
    if hex.len() != 32 || !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
        return None;
    }
    u128::from_str_radix(hex, 16).ok()
}

/// XXH3-128 of every byte of `path`, read as a regular file (a FIFO or a
/// device behind the name is refused, as the reader refuses it).
pub fn file_digest(path: &Path) -> Result<u128, DbError> {
    let mut f = super::reader::open_regular(path)?;
    digest_reader(&mut f).map_err(|source| DbError::Io {
        path: path.to_path_buf(),
        op: "read",
        source,
    })
}

/// XXH3-128 of everything `r` yields.
pub fn digest_reader(r: &mut impl std::io::Read) -> std::io::Result<u128> {
    let mut h = Xxh3::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        match r.read(&mut buf) {
            Ok(0) => return Ok(h.digest128()),
            Ok(n) => h.update(&buf[..n]),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
}

impl Catalogue {
    /// Reads and checks the manifest at `path` (a regular file of at most
    /// [`MAX_MANIFEST_BYTES`]); also returns its text.
    pub fn read(path: &Path) -> Result<(Catalogue, String), CatalogueError> {
        let text =
            crate::util::files::read_regular_text(path, MAX_MANIFEST_BYTES).map_err(|source| {
                CatalogueError::Read {
                    path: path.to_path_buf(),
                    source,
                }
            })?;
        Ok((Catalogue::parse(&text, path)?, text))
    }

    /// Parses and checks a manifest's text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Catalogue, CatalogueError> {
        let at = |pos: usize, what: String| {
            let (line, col) = line_col(text, pos);
            CatalogueError::Invalid {
                path: path.to_path_buf(),
                line,
                col,
                what,
            }
        };
        let raw: RawCatalogue = toml::from_str(text).map_err(|e| {
            let pos = e.span().map_or(0, |s| s.start);
            at(pos, e.message().trim().replace('\n', "; "))
        })?;
        if raw.garment.len() > MAX_ENTRIES {
            return Err(at(
                0,
                format!(
                    "{} garments listed, at most {MAX_ENTRIES} are offered",
                    raw.garment.len()
                ),
            ));
        }
        let key = |i: usize, k: &str| span_of(text, &format!("garment.{i}.{k}"));
        let mut entries: Vec<Entry> = Vec::with_capacity(raw.garment.len());
        for (i, r) in raw.garment.into_iter().enumerate() {
            if !is_garment_file_name(&r.file) {
                return Err(at(
                    key(i, "file"),
                    format!(
                        "file `{}`: expected a plain `NAME.garment` file name (no `/`, not hidden)",
                        r.file.escape_debug()
                    ),
                ));
            }
            if let Some(p) = entries.iter().find(|e| e.file == r.file) {
                return Err(at(
                    key(i, "file"),
                    format!(
                        "file `{}` is listed twice (order {} and {})",
                        r.file, p.order, r.order
                    ),
                ));
            }
            let name = r.display_name.trim();
            if name.is_empty()
                || r.display_name.len() > DISPLAY_NAME_LEN
                || name.chars().any(char::is_control)
            {
                return Err(at(
                    key(i, "display_name"),
                    format!(
                        "display_name of `{}`: 1 to {DISPLAY_NAME_LEN} bytes of text without control characters",
                        r.file
                    ),
                ));
            }
            if let Some(p) = entries.iter().find(|e| e.order == r.order) {
                return Err(at(
                    key(i, "order"),
                    format!(
                        "order {} of `{}` is also the order of `{}`: each garment needs its own place",
                        r.order, r.file, p.file
                    ),
                ));
            }
            let Some(digest) = parse_digest(&r.digest) else {
                return Err(at(
                    key(i, "digest"),
                    format!(
                        "digest of `{}`: expected `{DIGEST_PREFIX}` and 32 hex digits (`fitmirror db catalogue` fills it in)",
                        r.file
                    ),
                ));
            };
            entries.push(Entry {
                file: r.file,
                display_name: name.to_string(),
                order: r.order,
                digest,
            });
        }
        entries.sort_by_key(|e| e.order);
        Ok(Catalogue { entries })
    }

    /// The manifest text of this catalogue, entries in order.
    pub fn to_toml(&self) -> String {
        let raw = RawCatalogue {
            garment: self
                .entries
                .iter()
                .map(|e| RawEntry {
                    file: e.file.clone(),
                    display_name: e.display_name.clone(),
                    order: e.order,
                    digest: format_digest(e.digest),
                })
                .collect(),
        };
        let body = toml::to_string(&raw).unwrap_or_default();
        format!(
            "# fitmirror garment catalogue (docs/garment-catalogue.md).\n\
             # One [[garment]] per file; the selector shows them by `order`.\n\
             # `fitmirror db catalogue DIR` updates the digests.\n\n{body}"
        )
    }

    /// The entry for file name `file`.
    pub fn entry(&self, file: &str) -> Option<&Entry> {
        self.entries.iter().find(|e| e.file == file)
    }

    /// Puts `files` (garment paths of one folder, in folder order) in
    /// display order: the files this catalogue lists by their `order`, then
    /// the others in their folder order. Returns each file's catalogue
    /// display name (`None` for a file it does not list). Files the
    /// catalogue lists but `files` lacks are simply absent.
    pub fn arrange(&self, files: &mut Vec<PathBuf>) -> Vec<Option<String>> {
        let rank = |p: &PathBuf| {
            p.file_name()
                .and_then(|n| n.to_str())
                .and_then(|n| self.entries.iter().position(|e| e.file == n))
        };
        let mut keyed: Vec<(Option<usize>, usize, PathBuf)> = files
            .drain(..)
            .enumerate()
            .map(|(i, p)| (rank(&p), i, p))
            .collect();
        // Listed first (None sorts before Some, hence the flip).
        keyed.sort_by_key(|(r, i, _)| (r.is_none(), *r, *i));
        let mut names = Vec::with_capacity(keyed.len());
        for (r, _, p) in keyed {
            names.push(r.map(|r| self.entries[r].display_name.clone()));
            files.push(p);
        }
        names
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const D: &str = "xxh3-128:000102030405060708090a0b0c0d0e0f";

    fn entry(file: &str, name: &str, order: i64) -> String {
        format!(
            "[[garment]]\nfile = \"{file}\"\ndisplay_name = \"{name}\"\norder = {order}\ndigest = \"{D}\"\n\n"
        )
    }

    fn parse(text: &str) -> Result<Catalogue, String> {
        Catalogue::parse(text, Path::new("c.toml")).map_err(|e| e.to_string())
    }

    #[test]
    fn entries_come_sorted_by_order_and_round_trip() {
        let text = entry("b.garment", "Blue", 20) + &entry("a.garment", "Amber", 10);
        let c = parse(&text).unwrap();
        assert_eq!(c.entries[0].file, "a.garment");
        assert_eq!(c.entries[1].display_name, "Blue");
        assert_eq!(c.entries[0].digest, 0x000102030405060708090a0b0c0d0e0f);
        assert_eq!(parse(&c.to_toml()).unwrap(), c);
        assert_eq!(parse("").unwrap(), Catalogue::default());
    }

    #[test]
    fn problems_name_the_line_and_what() {
        let two = entry("a.garment", "A", 1);
        let cases = [
            (
                two.replace("a.garment", "../a.garment"),
                "2:1: file `../a.garment`",
            ),
            (
                two.replace("a.garment", ".a.garment"),
                "2:1: file `.a.garment`",
            ),
            (two.replace("a.garment", "a.txt"), "2:1: file `a.txt`"),
            (
                two.replace("= \"A\"", "= \"  \""),
                "3:1: display_name of `a.garment`",
            ),
            (two.replace(D, "xxh3-128:00"), "5:1: digest of `a.garment`"),
            (two.replace(D, "sha256:00"), "5:1: digest"),
            (two.replace("order = 1", "order = \"x\""), "4:9:"),
            (two.replace("order = 1\n", ""), "missing field `order`"),
            (two.clone() + "colour = 1\n", "unknown field `colour`"),
            (
                two.clone() + &entry("a.garment", "B", 2),
                "8:1: file `a.garment` is listed twice",
            ),
            (
                two.clone() + &entry("b.garment", "B", 1),
                "10:1: order 1 of `b.garment`",
            ),
            ("[[garment]\n".to_string(), "c.toml:1:"),
        ];
        for (text, want) in cases {
            let e = parse(&text).unwrap_err();
            assert!(e.contains(want), "{want:?} not in {e:?}\n{text}");
        }
    }

    #[test]
    fn arrange_puts_listed_files_first_in_their_order() {
        let c = parse(&(entry("c.garment", "Cyan", 1) + &entry("a.garment", "Amber", 2))).unwrap();
        let mut files: Vec<PathBuf> = ["a", "b", "c", "d"]
            .iter()
            .map(|n| PathBuf::from(format!("/g/{n}.garment")))
            .collect();
        let names = c.arrange(&mut files);
        let stems: Vec<_> = files
            .iter()
            .map(|p| p.file_stem().unwrap().to_str().unwrap())
            .collect();
        assert_eq!(stems, ["c", "a", "b", "d"]);
        assert_eq!(
            names,
            [
                Some("Cyan".to_string()),
                Some("Amber".to_string()),
                None,
                None
            ]
        );
    }

    #[test]
    fn digests_are_prefixed_hex() {
        assert_eq!(parse_digest(&format_digest(7)), Some(7));
        assert_eq!(parse_digest(&format_digest(u128::MAX)), Some(u128::MAX));
        assert_eq!(
            parse_digest("xxh3-128:+0000000000000000000000000000000"),
            None
        );
        assert_eq!(parse_digest(DIGEST_PREFIX), None);
        let mut r: &[u8] = b"garment bytes";
        assert_eq!(
            digest_reader(&mut r).unwrap(),
            xxhash_rust::xxh3::xxh3_128(b"garment bytes")
        );
    }
}
