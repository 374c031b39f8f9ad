//! The 6D parameters XML: body names in data-packet order, read by a minimal total parser.
//!
//! QTM answers `GetParameters 6D` with `<QTM_Parameters_Ver_M.m><The_6D>` holding one `<Body>`
//! per rigid body; the body's direct child `<Name>` is its name (a `<Mesh>` inside a body has a
//! `<Name>` too, which is not the body's). Versions up to 1.20 add a `<Bodies>` count and older
//! child elements, which are skipped. No XML library is used: the parser understands elements,
//! attributes (quoted values may hold `>`), comments, CDATA, processing instructions,
//! declarations and the predefined and numeric character references, and fails with an
//! [`XmlError`] (never a panic) on anything malformed.

/// Deepest element nesting accepted (QTM's documents are about 6 deep).
const MAX_DEPTH: usize = 64;

/// Errors reading the parameters XML.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum XmlError {
    /// A comment, CDATA section, tag or declaration is not closed.
    #[error("unterminated {0}")]
    Unterminated(&'static str),
    /// A tag without a name.
    #[error("tag without a name")]
    EmptyTag,
    /// A closing tag that does not match the open element.
    #[error("</{found}> closes <{open}>")]
    Mismatched {
        /// The open element (empty if none).
        open: String,
        /// The closing tag found.
        found: String,
    },
    /// The document ends inside an element.
    #[error("<{0}> is never closed")]
    Unclosed(String),
    /// Nesting deeper than the parser accepts.
    #[error("elements nested deeper than {MAX_DEPTH}")]
    TooDeep,
}

/// Names of the 6D bodies, in the order of the bodies in data packets. A body without a
/// `<Name>` gets an empty name (its place is kept). No `<The_6D>` element: no bodies.
pub fn body_names(xml: &str) -> Result<Vec<String>, XmlError> {
    let mut p = Parser::default();
    let mut rest = xml;
    while !rest.is_empty() {
        rest = p.step(rest)?;
    }
    match p.stack.last() {
        Some(open) => Err(XmlError::Unclosed(open.to_string())),
        None => Ok(p.names),
    }
}

/// A 6D parameters document for `names` in the shape QTM sends (protocol version `major.minor`,
/// at least 1.21), e.g. for a test server.
pub fn six_d_parameters_xml((major, minor): (u32, u32), names: &[&str]) -> String {
    let root = format!("QTM_Parameters_Ver_{major}.{minor}");
    let mut out = format!("<{root}>\n    <The_6D>\n");
    for name in names {
        out.push_str("        <Body>\n");
        out.push_str(&format!("            <Name>{}</Name>\n", escape(name)));
        out.push_str("            <Enabled>true</Enabled>\n            <Color R=\"0\" G=\"255\" B=\"0\"/>\n");
        out.push_str("            <Mesh>\n                <Name></Name>\n            </Mesh>\n");
        out.push_str("            <Points>\n                <Point X=\"0.0\" Y=\"0.0\" Z=\"0.0\" Name=\"m1\"/>\n");
        out.push_str("            </Points>\n        </Body>\n");
    }
    out.push_str(&format!("    </The_6D>\n</{root}>\n"));
    out
}

#[derive(Default)]
struct Parser<'a> {
    stack: Vec<&'a str>,
    names: Vec<String>,
    /// Text of the `The_6D/Body/Name` being read.
    name_text: Option<String>,
    /// Name of the `The_6D/Body` being read (its first `Name`).
    body_name: Option<String>,
}

impl<'a> Parser<'a> {
    /// Consume one construct at the start of `rest`; return what follows it.
    fn step(&mut self, rest: &'a str) -> Result<&'a str, XmlError> {
        if let Some(after) = rest.strip_prefix("<!--") {
            return Ok(split_at(after, "-->", "comment")?.1);
        }
        if let Some(after) = rest.strip_prefix("<![CDATA[") {
            let (text, after) = split_at(after, "]]>", "CDATA section")?;
            self.text(text);
            return Ok(after);
        }
        if let Some(after) = rest.strip_prefix("<?") {
            return Ok(split_at(after, "?>", "processing instruction")?.1);
        }
        if let Some(after) = rest.strip_prefix("<!") {
            return Ok(split_at(after, ">", "declaration")?.1);
        }
        if let Some(after) = rest.strip_prefix("</") {
            let (tag, after) = split_at(after, ">", "closing tag")?;
            self.close(tag.trim())?;
            return Ok(after);
        }
        if let Some(after) = rest.strip_prefix('<') {
            let (tag, after) = split_tag(after)?;
            let (tag, self_closing) = match tag.strip_suffix('/') {
                Some(t) => (t, true),
                None => (tag, false),
            };
            let name = tag.split_ascii_whitespace().next().ok_or(XmlError::EmptyTag)?;
            self.open(name)?;
            if self_closing {
                self.close(name)?;
            }
            return Ok(after);
        }
        let end = rest.find('<').unwrap_or(rest.len());
        if self.name_text.is_some() {
            self.text(&decode_entities(&rest[..end]));
        }
        Ok(&rest[end..])
    }

    /// True when the open elements end with `path` (innermost last).
    fn at(&self, path: &[&str]) -> bool {
        self.stack.ends_with(path)
    }

    fn open(&mut self, name: &'a str) -> Result<(), XmlError> {
        if self.stack.len() >= MAX_DEPTH {
            return Err(XmlError::TooDeep);
        }
        self.stack.push(name);
        if self.at(&["The_6D", "Body"]) {
            self.body_name = None;
        } else if self.at(&["The_6D", "Body", "Name"]) {
            self.name_text = Some(String::new());
        }
        Ok(())
    }

    fn close(&mut self, name: &str) -> Result<(), XmlError> {
        let open = self.stack.last().copied().unwrap_or_default();
        if open != name {
            return Err(XmlError::Mismatched { open: open.to_string(), found: name.to_string() });
        }
        if self.at(&["The_6D", "Body", "Name"]) {
            let text = self.name_text.take().unwrap_or_default();
            self.body_name.get_or_insert_with(|| text.trim().to_string());
        } else if self.at(&["The_6D", "Body"]) {
            self.names.push(self.body_name.take().unwrap_or_default());
        }
        self.stack.pop();
        Ok(())
    }

    fn text(&mut self, text: &str) {
        if let Some(t) = &mut self.name_text {
            t.push_str(text);
        }
    }
}

/// `(before, after)` around the first `pattern` in `s`.
fn split_at<'a>(s: &'a str, pattern: &str, what: &'static str) -> Result<(&'a str, &'a str), XmlError> {
    let i = s.find(pattern).ok_or(XmlError::Unterminated(what))?;
    Ok((&s[..i], &s[i + pattern.len()..]))
}

/// The inside of a start tag and what follows its `>`; a `>` inside a quoted attribute value
/// does not end the tag.
fn split_tag(s: &str) -> Result<(&str, &str), XmlError> {
    let mut quote = None;
    for (i, c) in s.char_indices() {
        match (quote, c) {
            (None, '"' | '\'') => quote = Some(c),
            (Some(q), _) if q == c => quote = None,
            (None, '>') => return Ok((&s[..i], &s[i + 1..])),
            _ => {}
        }
    }
    Err(XmlError::Unterminated("tag"))
}

/// Replace the predefined and numeric character references; others are kept as written.
fn decode_entities(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut rest = s;
    while let Some(i) = rest.find('&') {
        out.push_str(&rest[..i]);
        rest = &rest[i..];
        let decoded = rest.find(';').filter(|&j| j <= 12).and_then(|j| Some((entity(&rest[1..j])?, j)));
        match decoded {
            Some((c, j)) => {
                out.push(c);
                rest = &rest[j + 1..];
            }
            None => {
                out.push('&');
                rest = &rest[1..];
            }
        }
    }
    out.push_str(rest);
    out
}

fn entity(name: &str) -> Option<char> {
    match name {
        "lt" => Some('<'),
        "gt" => Some('>'),
        "amp" => Some('&'),
        "quot" => Some('"'),
        "apos" => Some('\''),
        _ => {
            let code = name.strip_prefix('#')?;
            let n = match code.strip_prefix(['x', 'X']) {
                Some(hex) => u32::from_str_radix(hex, 16).ok()?,
                None => code.parse().ok()?,
            };
            char::from_u32(n)
        }
    }
}

fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '&' => out.push_str("&amp;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            _ => out.push(c),
        }
    }
    out
}
