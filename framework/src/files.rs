//! Reading a text file with a size limit: a file that is larger (or a device such as
//! `/dev/zero` that never ends) is refused before it fills memory.

use std::io::Read;
use std::path::Path;

/// The default limit on a configuration or calibration file steer reads, bytes (16 MiB: the
/// largest MPEM calibration we know is under 100 kB).
pub const CONFIG_FILE_LIMIT: u64 = 16 << 20;

/// The limit on a data file (a plan, a shard, a recorded run), bytes (256 MiB).
pub const DATA_FILE_LIMIT: u64 = 256 << 20;

/// Reads `path` as UTF-8 text, refusing one of more than `limit` bytes without reading past
/// the limit.
///
/// # Errors
/// The file's [`std::io::Error`]; [`std::io::ErrorKind::InvalidData`] for a file over the limit
/// (the message names the limit) or text that is not UTF-8.
///
/// # Example
/// ```
/// let dir = std::env::temp_dir().join(format!("steer-files-doc-{}", std::process::id()));
/// std::fs::create_dir_all(&dir)?;
/// let f = dir.join("small.toml");
/// std::fs::write(&f, "a = 1\n")?;
/// assert_eq!(steer_framework::files::read_capped(&f, 1024)?, "a = 1\n");
/// let e = steer_framework::files::read_capped(&f, 3).unwrap_err();
/// assert!(e.to_string().contains("3-byte limit"));
/// # if cfg!(unix) { assert!(steer_framework::files::read_capped("/dev/zero".as_ref(), 1 << 20).is_err()); }
/// # std::fs::remove_dir_all(&dir)?;
/// # Ok::<(), std::io::Error>(())
/// ```
pub fn read_capped(path: &Path, limit: u64) -> Result<String, std::io::Error> {
    let file = std::fs::File::open(path)?;
    let mut bytes = Vec::new();
    file.take(limit.saturating_add(1)).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("larger than the {limit}-byte limit on this kind of file"),
        ));
    }
    String::from_utf8(bytes).map_err(|e| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("not UTF-8 text: {e}"),
        )
    })
}

/// `Err((line, column))` of the first alias in `text`; `Ok` when there is none or the text is
/// not YAML (the loader then reports the syntax error itself). Every calibration reader calls
/// it before loading: the loader copies the anchored subtree at each alias, and a few hundred
/// bytes of nested aliases grow into gigabytes ("billion laughs"). Feature `yaml`.
///
/// # Example
/// ```
/// use steer_framework::files::refuse_yaml_aliases;
/// let bomb = "a: &a [x, x, x]\nb: [*a, *a, *a]\n";
/// assert_eq!(refuse_yaml_aliases(bomb), Err((2, 5)));
/// assert_eq!(refuse_yaml_aliases("a: [1, 2]\nb: {c: 3}\n"), Ok(()));
/// ```
#[cfg(feature = "yaml")]
pub fn refuse_yaml_aliases(text: &str) -> Result<(), (usize, usize)> {
    use yaml_rust2::parser::{Event, Parser};
    let mut parser = Parser::new_from_str(text);
    loop {
        match parser.next_token() {
            Ok((Event::Alias(_), mark)) => return Err((mark.line(), mark.col() + 1)),
            Ok((Event::StreamEnd, _)) | Err(_) => return Ok(()),
            Ok(_) => {}
        }
    }
}

#[cfg(all(test, feature = "yaml"))]
mod yaml_tests {
    #[test]
    fn an_alias_bomb_is_refused_and_plain_yaml_is_not() {
        let bomb = "a: &a [x, x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]\nc: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b]\n";
        assert_eq!(super::refuse_yaml_aliases(bomb), Err((2, 8)));
        assert_eq!(super::refuse_yaml_aliases("a: [1, 2]\nb: {c: 3}\n"), Ok(()));
    }
}
