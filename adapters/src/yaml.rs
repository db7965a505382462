//! The YAML guard of every calibration reader: aliases are refused before the document is
//! loaded, since the loader copies the anchored subtree at each alias and a few hundred bytes of
//! nested aliases grow into gigabytes ("billion laughs").

use yaml_rust2::parser::{Event, Parser};

/// `Err((line, column))` of the first alias in `text`; `Ok` when there is none or the text is
/// not YAML (the loader then reports the syntax error itself).
pub(crate) fn refuse_aliases(text: &str) -> Result<(), (usize, usize)> {
    let mut parser = Parser::new_from_str(text);
    loop {
        match parser.next_token() {
            Ok((Event::Alias(_), mark)) => return Err((mark.line(), mark.col() + 1)),
            Ok((Event::StreamEnd, _)) | Err(_) => return Ok(()),
            Ok(_) => {}
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn an_alias_bomb_is_refused_and_plain_yaml_is_not() {
        let bomb = "a: &a [x, x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]\nc: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b]\n";
        assert_eq!(super::refuse_aliases(bomb), Err((2, 8)));
        assert_eq!(super::refuse_aliases("a: [1, 2]\nb: {c: 3}\n"), Ok(()));
    }
}
