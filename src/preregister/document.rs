//! A pre-registration as plain parts (sections of paragraphs, fields, lists and tables),
//! written out as Markdown and as a self-contained HTML page from the same parts, so that
//! both say the same.

/// One part of a section.
#[derive(Debug, Clone, PartialEq)]
pub enum Block {
    Paragraph(String),
    /// A heading inside a section (one hypothesis, one measure).
    Heading(String),
    /// Labelled values, e.g. "Measure: performance ratio".
    Fields(Vec<(String, String)>),
    List(Vec<String>),
    Table {
        head: Vec<String>,
        rows: Vec<Vec<String>>,
    },
    /// Text shown as written: a model formula, a fingerprint.
    Code(String),
}

/// A numbered section: the AsPredicted question it answers and OSF's template part.
#[derive(Debug, Clone, PartialEq)]
pub struct Section {
    pub title: String,
    pub blocks: Vec<Block>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Document {
    pub title: String,
    /// What the document was written from, under the title.
    pub preface: Vec<Block>,
    pub sections: Vec<Section>,
}

/// Markdown's inline marks and HTML's start of a tag, escaped so that a study file's text
/// reads as written.
fn md(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        if matches!(c, '\\' | '*' | '`' | '<' | '>' | '[' | ']' | '|') {
            out.push('\\');
        }
        out.push(c);
    }
    out.replace('\n', " ")
}

fn html(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

fn md_block(out: &mut String, b: &Block) {
    match b {
        Block::Paragraph(p) => *out += &format!("{}\n\n", md(p)),
        Block::Heading(h) => *out += &format!("### {}\n\n", md(h)),
        Block::Fields(f) => {
            for (k, v) in f {
                *out += &format!("- **{}:** {}\n", md(k), md(v));
            }
            out.push('\n');
        }
        Block::List(items) => {
            for i in items {
                *out += &format!("- {}\n", md(i));
            }
            out.push('\n');
        }
        Block::Table { head, rows } => {
            let row = |cells: &[String]| format!("| {} |\n", cells.iter().map(|c| md(c)).collect::<Vec<_>>().join(" | "));
            *out += &row(head);
            *out += &format!("|{}\n", "---|".repeat(head.len()));
            for r in rows {
                *out += &row(r);
            }
            out.push('\n');
        }
        // A fence longer than any run of backticks in the text.
        Block::Code(c) => *out += &format!("````\n{c}\n````\n\n"),
    }
}

fn html_block(out: &mut String, b: &Block) {
    match b {
        Block::Paragraph(p) => *out += &format!("<p>{}</p>\n", html(p)),
        Block::Heading(h) => *out += &format!("<h3>{}</h3>\n", html(h)),
        Block::Fields(f) => {
            out.push_str("<dl>\n");
            for (k, v) in f {
                *out += &format!("<dt>{}</dt><dd>{}</dd>\n", html(k), html(v));
            }
            out.push_str("</dl>\n");
        }
        Block::List(items) => {
            out.push_str("<ul>\n");
            for i in items {
                *out += &format!("<li>{}</li>\n", html(i));
            }
            out.push_str("</ul>\n");
        }
        Block::Table { head, rows } => {
            out.push_str("<table>\n<thead><tr>");
            for h in head {
                *out += &format!("<th>{}</th>", html(h));
            }
            out.push_str("</tr></thead>\n<tbody>\n");
            for r in rows {
                out.push_str("<tr>");
                for c in r {
                    *out += &format!("<td>{}</td>", html(c));
                }
                out.push_str("</tr>\n");
            }
            out.push_str("</tbody>\n</table>\n");
        }
        Block::Code(c) => *out += &format!("<pre><code>{}</code></pre>\n", html(c)),
    }
}

/// Printed, the page keeps tables and definitions whole and shows no colours it needs.
const STYLE: &str = "body{font-family:Georgia,'Times New Roman',serif;max-width:46rem;margin:2rem auto;padding:0 1rem;line-height:1.45;color:#111}
h1{font-size:1.6rem}h2{font-size:1.25rem;margin-top:2rem;border-bottom:1px solid #999}h3{font-size:1.05rem}
table{border-collapse:collapse;margin:0.5rem 0;font-size:0.9rem}th,td{border:1px solid #999;padding:0.2rem 0.4rem;text-align:left;vertical-align:top}
dl{display:grid;grid-template-columns:max-content auto;gap:0.2rem 0.8rem}dt{font-weight:bold}dd{margin:0}
pre{white-space:pre-wrap;word-break:break-all;background:#f4f4f4;padding:0.4rem}
@media print{body{margin:0;max-width:none;font-size:10.5pt}h2{break-after:avoid}table,dl,pre{break-inside:avoid}pre{background:none;border:1px solid #999}}";

impl Document {
    pub fn markdown(&self) -> String {
        let mut out = format!("# {}\n\n", md(&self.title));
        for b in &self.preface {
            md_block(&mut out, b);
        }
        for s in &self.sections {
            out += &format!("## {}\n\n", md(&s.title));
            for b in &s.blocks {
                md_block(&mut out, b);
            }
        }
        format!("{}\n", out.trim_end())
    }

    /// A page with no outside resources: its style inline, nothing loaded.
    pub fn html(&self) -> String {
        let mut out = format!(
            "<!doctype html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n<title>{}</title>\n<style>\n{STYLE}\n</style>\n</head>\n<body>\n<h1>{}</h1>\n",
            html(&self.title),
            html(&self.title)
        );
        for b in &self.preface {
            html_block(&mut out, b);
        }
        for s in &self.sections {
            out += &format!("<section>\n<h2>{}</h2>\n", html(&s.title));
            for b in &s.blocks {
                html_block(&mut out, b);
            }
            out.push_str("</section>\n");
        }
        out.push_str("</body>\n</html>\n");
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn doc(text: &str) -> Document {
        Document {
            title: text.into(),
            preface: vec![],
            sections: vec![Section {
                title: "1. Data".into(),
                blocks: vec![
                    Block::Paragraph(text.into()),
                    Block::Fields(vec![("Claim".into(), text.into())]),
                    Block::Table { head: vec!["a".into()], rows: vec![vec![text.into()]] },
                    Block::Code(text.into()),
                ],
            }],
        }
    }

    #[test]
    fn the_page_escapes_what_the_study_file_says() {
        let page = doc("<script>alert('x')</script> & \"y\"").html();
        assert!(!page.contains("<script>"), "{page}");
        assert!(page.contains("&lt;script&gt;alert(&#39;x&#39;)&lt;/script&gt; &amp; &quot;y&quot;"), "{page}");
        assert!(!page.contains("src=") && !page.contains("href="), "nothing loaded from elsewhere");
    }

    #[test]
    fn markdown_keeps_marks_and_table_bars_as_text() {
        let m = doc("a | b *c* <d>").markdown();
        assert!(m.contains("| a \\| b \\*c\\* \\<d\\> |"), "{m}");
        assert!(m.contains("- **Claim:** a \\| b \\*c\\* \\<d\\>"), "{m}");
        assert!(m.contains("````\na | b *c* <d>\n````"), "code as written: {m}");
    }
}
