//! `index.html`: one self-contained page (no network) for a `feasible run` — plan, pruning,
//! Pareto front linked to the designs, an interactive 3D view and the check table.
//!
//! Everything the page shows is inlined: the front as the run's SVG, pictures as base64 PNG
//! data URIs, and the chosen design's mesh as JSON for a small canvas viewer written here
//! (orthographic, painter's algorithm, Lambert shading, drag to rotate), a documented stand-in
//! for three.js that needs no external script. The page sets `data-viewer="ready"` on its body
//! once the viewer has drawn, which the browser test reads.

use std::fmt::Write as _;
use std::path::Path;

use base64::Engine as _;
use serde_json::Value;

use crate::error::{Error, Result};

/// At most this many triangles go into the inline 3D view (larger designs are linked only).
pub const MAX_VIEW_TRIANGLES: usize = 80_000;

/// Write `dir/index.html` from the run report `r` (the `report.json` value); pictures and
/// meshes are read from `dir`.
pub fn write_index(dir: &Path, r: &Value) -> Result<()> {
    let mut h = String::with_capacity(1 << 20);
    let name = esc(r["name"].as_str().unwrap_or("problem"));
    let all_ok = r["all_ok"].as_bool().unwrap_or(false);
    let _ = write!(
        h,
        "<!doctype html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>feasible: {name}</title>\
         <style>{CSS}</style></head><body><h1>feasible run: {name}</h1>"
    );
    let designs = r["designs"].as_array().cloned().unwrap_or_default();
    let _ = write!(
        h,
        "<p class=\"summary {}\" id=\"summary\">{} designs checked against every requirement: {}. \
         Stopped: {}. Total {} s (prune {} s, explore {} s, check {} s).</p>",
        if all_ok { "ok" } else { "fail" },
        designs.len(),
        if all_ok { "all pass" } else { "some fail" },
        esc(r["stop_text"].as_str().unwrap_or("")),
        num(&r["seconds"]["total"]),
        num(&r["seconds"]["prune"]),
        num(&r["seconds"]["explore"]),
        num(&r["seconds"]["check"]),
    );

    // The plan.
    h.push_str("<h2>Plan</h2><table id=\"plan\"><tr><th>requirement</th><th>kind</th><th>class</th><th>why</th></tr>");
    for q in r["plan"]["requirements"].as_array().into_iter().flatten() {
        let _ = write!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(q["name"].as_str().unwrap_or("")),
            esc(q["kind"].as_str().unwrap_or("")),
            esc(&class_text(&q["class"])),
            esc(q["reason"].as_str().unwrap_or(""))
        );
    }
    h.push_str("</table>");

    // Pruning.
    let p = &r["prune"];
    let _ = write!(
        h,
        "<h2>Pruning</h2><p>Maximal element: volume {} of the domain's {} (preserved {}); \
         <a href=\"maximal.stl\">maximal.stl</a>, <a href=\"maximal.grid\">maximal.grid</a>.</p>\
         <table><tr><th>constraint</th><th>kind</th><th>removed volume</th><th>seconds</th></tr>",
        num(&p["maximal_volume"]),
        num(&p["domain_volume"]),
        num(&p["preserved_volume"])
    );
    for c in p["constraints"].as_array().into_iter().flatten() {
        let _ = write!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(c["name"].as_str().unwrap_or("")),
            esc(c["kind"].as_str().unwrap_or("")),
            num(&c["removed_volume"]),
            num(&c["seconds"])
        );
    }
    h.push_str("</table>");
    let _ = write!(
        h,
        "<figure><img alt=\"maximal element\" src=\"{}\"><figcaption>Domain (grey), cells each \
         constraint removes (colours), the maximal element (blue), preserved cells (green).\
         </figcaption></figure>",
        png_uri(&dir.join("section.png"))?
    );

    // The front and its designs.
    let svg = std::fs::read_to_string(dir.join("pareto.svg"))
        .map_err(|e| Error::io(dir.join("pareto.svg"), e))?;
    let _ = write!(
        h,
        "<h2>Pareto front</h2><div id=\"plot\">{}</div><div class=\"designs\">",
        svg.trim_start_matches(|c| c != '<')
    );
    let undelivered = r["undelivered"]
        .as_array()
        .map_or(&[][..], |a| a.as_slice());
    if !undelivered.is_empty() {
        let count = |key: &str| undelivered.iter().filter(|u| u[key] == true).count();
        let _ = write!(
            h,
            "<p class=\"undelivered\">Not delivered: {} traced designs above the mass limit and              {} above the deflection limit (intermediate iterates of the trace).</p>",
            count("above_mass_limit"),
            count("above_max_displacement")
        );
    }
    for d in &designs {
        let f = &d["files"];
        let vf = f["volume_fraction"].as_f64().unwrap_or(0.0);
        let ok = d["check"]["all_ok"].as_bool().unwrap_or(false);
        let _ = write!(
            h,
            "<figure id=\"vf_{vf:.3}\"><a href=\"{png}\"><img alt=\"design at {vf:.3}\" src=\"{uri}\"></a>\
             <figcaption>vf {vf:.3} {mark} — <a href=\"{stl}\">stl</a> <a href=\"{glb}\">glb</a> \
             <a href=\"{threemf}\">3mf</a> <a href=\"{grid}\">grid</a></figcaption></figure>",
            png = esc(f["png"].as_str().unwrap_or("")),
            uri = png_uri(&dir.join(f["png"].as_str().unwrap_or("")))?,
            mark = if ok { "✓" } else { "✗" },
            stl = esc(f["stl"].as_str().unwrap_or("")),
            glb = esc(f["glb"].as_str().unwrap_or("")),
            threemf = esc(f["threemf"].as_str().unwrap_or("")),
            grid = esc(f["grid"].as_str().unwrap_or("")),
        );
    }
    h.push_str("</div>");
    if let Some(f) = r["front_3mf"].as_str() {
        let _ = write!(
            h,
            "<p>Every design on one plate, side by side: <a href=\"{0}\">{0}</a> (3MF, millimetres).</p>",
            esc(f)
        );
    }

    // The 3D view of the lightest design.
    if let Some(d) = designs.last() {
        let stl = d["files"]["stl"].as_str().unwrap_or("");
        let mesh = crate::geom::load_mesh(dir.join(stl))?;
        let vf = d["files"]["volume_fraction"].as_f64().unwrap_or(0.0);
        if mesh.triangles.len() <= MAX_VIEW_TRIANGLES {
            let mut json = String::from("{\"v\":[");
            for (i, v) in mesh.vertices.iter().enumerate() {
                let _ = write!(
                    json,
                    "{}{:.4},{:.4},{:.4}",
                    if i > 0 { "," } else { "" },
                    v.x,
                    v.y,
                    v.z
                );
            }
            json.push_str("],\"t\":[");
            for (i, t) in mesh.triangles.iter().enumerate() {
                let _ = write!(
                    json,
                    "{}{},{},{}",
                    if i > 0 { "," } else { "" },
                    t[0],
                    t[1],
                    t[2]
                );
            }
            json.push_str("]}");
            let _ = write!(
                h,
                "<h2>3D view: the design at vf {vf:.3}</h2><p>Drag to rotate.</p>\
                 <canvas id=\"view\" width=\"720\" height=\"480\"></canvas>\
                 <script>const MESH = {json};\n{VIEWER}</script>"
            );
        } else {
            let _ = write!(
                h,
                "<h2>3D view</h2><p>The design at vf {vf:.3} has {} triangles, more than the inline \
                 view takes ({MAX_VIEW_TRIANGLES}); open <a href=\"{}\">its mesh</a>.</p>\
                 <script>document.body.dataset.viewer = \"ready\";</script>",
                mesh.triangles.len(),
                esc(stl)
            );
        }
    }

    // The check table: requirements × designs.
    h.push_str("<h2>Checks</h2><table id=\"checks\"><tr><th>requirement</th><th>class</th>");
    for d in &designs {
        let _ = write!(
            h,
            "<th>vf {:.3}</th>",
            d["files"]["volume_fraction"].as_f64().unwrap_or(0.0)
        );
    }
    h.push_str("</tr>");
    check_rows(&mut h, &designs, "rows", "", "check");
    // The delivered meshes' own rows, beside the grids'.
    if designs.iter().any(|d| {
        d["check"]["mesh_rows"]
            .as_array()
            .is_some_and(|a| !a.is_empty())
    }) {
        let _ = write!(
            h,
            "<tr><th colspan=\"{}\">the delivered mesh of each design, itself against every pointwise constraint (vertices and dense surface samples)</th></tr>",
            designs.len() + 2
        );
        check_rows(&mut h, &designs, "mesh_rows", " (mesh)", "check mesh");
    }
    h.push_str("</table><p>Data: <a href=\"report.json\">report.json</a>, <a href=\"pareto.csv\">pareto.csv</a>, <a href=\"problem.toml\">problem.toml</a>.</p></body></html>\n");
    let path = dir.join("index.html");
    std::fs::write(&path, h).map_err(|e| Error::io(&path, e))
}

/// One table row per requirement named in the first design's `key` rows (`rows` or
/// `mesh_rows`), one cell per design: pass/FAIL with the margin, the detail and the worst point
/// as the cell's title.
fn check_rows(h: &mut String, designs: &[Value], key: &str, suffix: &str, class: &str) {
    let names: Vec<String> = designs
        .first()
        .and_then(|d| d["check"][key].as_array())
        .map(|rows| {
            rows.iter()
                .filter_map(|r| r["name"].as_str().map(str::to_string))
                .collect()
        })
        .unwrap_or_default();
    for n in &names {
        let class_of = designs[0]["check"][key]
            .as_array()
            .and_then(|rows| rows.iter().find(|r| r["name"] == n.as_str()))
            .map(|r| class_text(&r["class"]))
            .unwrap_or_default();
        let _ = write!(
            h,
            "<tr class=\"{class}\"><td>{}{}</td><td>{}</td>",
            esc(n),
            esc(suffix),
            esc(&class_of)
        );
        for d in designs {
            let row = d["check"][key]
                .as_array()
                .and_then(|rows| rows.iter().find(|r| r["name"] == n.as_str()));
            let cell = match row {
                Some(r) => {
                    let (cls, mark) = match r["ok"].as_bool() {
                        Some(true) => ("ok", "pass"),
                        Some(false) => ("fail", "FAIL"),
                        None => ("value", ""),
                    };
                    let shown = if r["margin"].is_number() {
                        format!("margin {}", num(&r["margin"]))
                    } else {
                        num(&r["value"])
                    };
                    let at = match r["worst_point"].as_array() {
                        Some(p) => format!(
                            "; worst point ({})",
                            p.iter().map(num).collect::<Vec<_>>().join(", ")
                        ),
                        None => String::new(),
                    };
                    format!(
                        "<td class=\"{cls}\" title=\"{}{}\">{mark} {} {}</td>",
                        esc(r["detail"].as_str().unwrap_or("")),
                        esc(&at),
                        esc(&shown),
                        esc(r["unit"].as_str().unwrap_or(""))
                    )
                }
                None => "<td>-</td>".into(),
            };
            h.push_str(&cell);
        }
        h.push_str("</tr>");
    }
}

fn class_text(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

fn num(v: &Value) -> String {
    crate::workflow::check::num(v.as_f64())
}

/// HTML-escape text.
fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A PNG file as a data URI.
fn png_uri(path: &Path) -> Result<String> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    Ok(format!(
        "data:image/png;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(bytes)
    ))
}

const CSS: &str = "body{font-family:sans-serif;max-width:1200px;margin:2em auto;color:#222}\
table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;padding:3px 8px;font-size:13px}\
td.ok{background:#e6f4e6}td.fail{background:#f9dada;font-weight:bold}td.value{color:#555}\
.summary{font-size:17px;padding:8px}.summary.ok{background:#e6f4e6}.summary.fail{background:#f9dada}\
.designs{display:flex;flex-wrap:wrap;gap:12px}.designs img{max-width:260px;border:1px solid #ddd}\
figure img{max-width:100%}canvas{border:1px solid #ccc;cursor:grab}";

/// The canvas viewer: centre and scale the mesh, rotate by dragging, sort triangles by depth.
const VIEWER: &str = r#"(function () {
  const cv = document.getElementById('view'), g = cv.getContext('2d');
  const v = MESH.v, t = MESH.t, n = v.length / 3;
  let lo = [1e300, 1e300, 1e300], hi = [-1e300, -1e300, -1e300];
  for (let i = 0; i < n; i++) for (let a = 0; a < 3; a++) {
    lo[a] = Math.min(lo[a], v[3 * i + a]); hi[a] = Math.max(hi[a], v[3 * i + a]);
  }
  const c = [0, 1, 2].map(a => (lo[a] + hi[a]) / 2);
  const r = Math.max(1e-9, Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]) / 2);
  let yaw = -0.5, pitch = 0.6;
  function draw() {
    const cy = Math.cos(yaw), sy = Math.sin(yaw), cp = Math.cos(pitch), sp = Math.sin(pitch);
    const s = 0.45 * Math.min(cv.width, cv.height) / r;
    const p = new Float64Array(3 * n);
    for (let i = 0; i < n; i++) {
      const x = v[3 * i] - c[0], y = v[3 * i + 1] - c[1], z = v[3 * i + 2] - c[2];
      const x1 = cy * x - sy * y, y1 = sy * x + cy * y;
      p[3 * i] = x1; p[3 * i + 1] = cp * y1 - sp * z; p[3 * i + 2] = sp * y1 + cp * z;
    }
    const m = t.length / 3, order = [], shade = new Float64Array(m);
    for (let k = 0; k < m; k++) {
      const a = 3 * t[3 * k], b = 3 * t[3 * k + 1], d = 3 * t[3 * k + 2];
      const ux = p[b] - p[a], uy = p[b + 1] - p[a + 1], uz = p[b + 2] - p[a + 2];
      const wx = p[d] - p[a], wy = p[d + 1] - p[a + 1], wz = p[d + 2] - p[a + 2];
      const nx = uy * wz - uz * wy, ny = uz * wx - ux * wz, nz = ux * wy - uy * wx;
      const len = Math.hypot(nx, ny, nz) || 1;
      shade[k] = Math.abs(nz / len) * 0.75 + 0.25 * Math.abs(nx / len);
      order.push([p[a + 1] + p[b + 1] + p[d + 1], k]);
    }
    order.sort((q, w) => w[0] - q[0]);
    g.fillStyle = '#fff'; g.fillRect(0, 0, cv.width, cv.height);
    for (const [, k] of order) {
      const a = 3 * t[3 * k], b = 3 * t[3 * k + 1], d = 3 * t[3 * k + 2];
      const l = Math.round(60 + 170 * shade[k]);
      g.fillStyle = g.strokeStyle = 'rgb(' + (l * 0.35 | 0) + ',' + (l * 0.55 | 0) + ',' + l + ')';
      g.beginPath();
      g.moveTo(cv.width / 2 + s * p[a], cv.height / 2 - s * p[a + 2]);
      g.lineTo(cv.width / 2 + s * p[b], cv.height / 2 - s * p[b + 2]);
      g.lineTo(cv.width / 2 + s * p[d], cv.height / 2 - s * p[d + 2]);
      g.closePath(); g.fill(); g.stroke();
    }
    document.body.dataset.viewer = 'ready';
  }
  let drag = null;
  cv.addEventListener('mousedown', e => { drag = [e.clientX, e.clientY]; });
  window.addEventListener('mouseup', () => { drag = null; });
  window.addEventListener('mousemove', e => {
    if (!drag) return;
    yaw += (e.clientX - drag[0]) * 0.01; pitch += (e.clientY - drag[1]) * 0.01;
    drag = [e.clientX, e.clientY]; draw();
  });
  draw();
})();"#;
