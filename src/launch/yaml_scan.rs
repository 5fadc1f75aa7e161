//! A pre-pass over a spec's YAML tokens that bounds collection nesting before `serde_norway` reads it.
//!
//! `serde_norway` stops nesting at 128 levels, but only after libyaml has scanned the whole document,
//! and libyaml's scanner does work proportional to the flow nesting level for every token: a file of
//! `[[[[…` runs for many minutes. This pass runs the same scanner token by token and stops at the
//! first collection nested deeper than the limit, so its work is linear in the input.

use std::mem::MaybeUninit;
use unsafe_libyaml_norway as unsafe_y;

/// Line and column (1-based) of the first collection nested more than `max` deep (block and flow
/// collections counted alike, the top-level one as 1), or `None`. A syntax error ends the scan with
/// `None`, leaving it to the real parser to report.
pub(super) fn too_deep(text: &str, max: usize) -> Option<(u64, u64)> {
    // SAFETY: the parser is initialised before use and deleted once; `text` outlives it; each token
    // is deleted after its type and mark are read.
    unsafe {
        let mut parser = MaybeUninit::<unsafe_y::yaml_parser_t>::uninit();
        let p = parser.as_mut_ptr();
        if unsafe_y::yaml_parser_initialize(p).fail {
            return None;
        }
        unsafe_y::yaml_parser_set_encoding(p, unsafe_y::YAML_UTF8_ENCODING);
        unsafe_y::yaml_parser_set_input_string(p, text.as_ptr(), text.len() as u64);
        let mut depth = 0usize;
        let mut found = None;
        loop {
            let mut tok = MaybeUninit::<unsafe_y::yaml_token_t>::uninit();
            let t = tok.as_mut_ptr();
            if unsafe_y::yaml_parser_scan(p, t).fail {
                break;
            }
            let (ty, mark) = ((*t).type_, (*t).start_mark);
            unsafe_y::yaml_token_delete(t);
            match ty {
                unsafe_y::YAML_BLOCK_SEQUENCE_START_TOKEN
                | unsafe_y::YAML_BLOCK_MAPPING_START_TOKEN
                | unsafe_y::YAML_FLOW_SEQUENCE_START_TOKEN
                | unsafe_y::YAML_FLOW_MAPPING_START_TOKEN => {
                    depth += 1;
                    if depth > max {
                        found = Some((mark.line + 1, mark.column + 1));
                        break;
                    }
                }
                unsafe_y::YAML_BLOCK_END_TOKEN
                | unsafe_y::YAML_FLOW_SEQUENCE_END_TOKEN
                | unsafe_y::YAML_FLOW_MAPPING_END_TOKEN => depth = depth.saturating_sub(1),
                unsafe_y::YAML_STREAM_END_TOKEN | unsafe_y::YAML_NO_TOKEN => break,
                _ => {}
            }
        }
        unsafe_y::yaml_parser_delete(p);
        found
    }
}

#[cfg(test)]
mod tests {
    use super::too_deep;

    #[test]
    fn counts_block_and_flow_nesting() {
        assert_eq!(too_deep("a: [1, {b: [2]}]\n", 4), None);
        assert_eq!(too_deep("a: [1, {b: [2]}]\n", 3), Some((1, 12)));
        assert_eq!(too_deep("a:\n  b:\n    c: 1\n", 2), Some((3, 5)));
        assert_eq!(too_deep(&"[".repeat(1 << 20), 32), Some((1, 33)));
        assert_eq!(too_deep("a: [\n", 32), None, "a syntax error is left to the parser");
    }
}
