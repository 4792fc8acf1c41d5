//! SVG pictures of a world: obstacles, spawn pose, scale bar, and optionally a trajectory
//! coloured by time (crashes marked) and the lidar rays at a pose. Hand-written SVG text.

use std::fmt::Write as _;
use std::path::Path;

use crate::error::Result;
use crate::lidar::Lidar;
use crate::pose::Pose;
use crate::world::{Outline, SpawnArea, World};

/// Viridis, sampled at 9 stops (matplotlib's colormap), for colouring by time.
const VIRIDIS: [[u8; 3]; 9] = [
    [68, 1, 84],
    [71, 44, 122],
    [59, 81, 139],
    [44, 113, 142],
    [33, 144, 141],
    [39, 173, 129],
    [92, 200, 99],
    [170, 220, 50],
    [253, 231, 37],
];

/// The viridis colour at `t` in `[0, 1]`, as `#rrggbb`.
fn viridis(t: f64) -> String {
    let t = t.clamp(0.0, 1.0) * (VIRIDIS.len() - 1) as f64;
    let i = (t.floor() as usize).min(VIRIDIS.len() - 2);
    let f = t - i as f64;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    let mix = |k: usize| (f64::from(a[k]) * (1.0 - f) + f64::from(b[k]) * f).round() as u8;
    format!("#{:02x}{:02x}{:02x}", mix(0), mix(1), mix(2))
}

#[derive(Clone, Debug)]
struct Rays {
    pose: Pose,
    angles: Vec<f64>,
    ranges: Vec<f64>,
    observed: Vec<usize>,
    max_range: f64,
}

/// A picture of a world, built step by step and rendered with [`Picture::to_svg`] or
/// [`Picture::write`].
///
/// ```
/// # use sim2d::{Picture, Pose, World, Lidar, SensorProfile};
/// let world = World::from_toml_str(
///     "name = \"room\"\n[[box]]\ncx = 2.0\ncy = 0.0\nlength = 2.0\nthickness = 0.1\nyaw = 1.5708\n",
///     "room.toml",
/// )?;
/// let path = [Pose::new(0.0, 0.0, 0.0), Pose::new(0.5, 0.1, 0.2), Pose::new(1.0, 0.3, 0.4)];
/// let svg = Picture::new(&world)
///     .title("room")
///     .trajectory(&path)
///     .crashes(&[2])
///     .lidar(Pose::new(0.0, 0.0, 0.0), &Lidar::profile(SensorProfile::Paper))
///     .to_svg();
/// assert!(svg.starts_with("<svg"));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Clone, Debug)]
#[must_use]
pub struct Picture<'a> {
    world: &'a World,
    px_per_m: f64,
    margin_m: f64,
    title: Option<String>,
    trajectory: &'a [Pose],
    crashes: &'a [usize],
    breaks: &'a [usize],
    rays: Option<Rays>,
    robot_radius: f64,
    show_spawn: bool,
}

impl<'a> Picture<'a> {
    /// A picture of `world` at 80 pixels per metre with the spawn pose drawn.
    pub fn new(world: &'a World) -> Self {
        Self {
            world,
            px_per_m: 80.0,
            margin_m: 0.4,
            title: None,
            trajectory: &[],
            crashes: &[],
            breaks: &[],
            rays: None,
            robot_radius: 0.178,
            show_spawn: true,
        }
    }

    /// Pixels per metre.
    pub fn scale(mut self, px_per_m: f64) -> Self {
        if px_per_m.is_finite() && px_per_m > 0.0 {
            self.px_per_m = px_per_m;
        }
        self
    }

    /// A title line above the world (default: the world's name).
    pub fn title(mut self, title: impl Into<String>) -> Self {
        self.title = Some(title.into());
        self
    }

    /// The robot's body radius for the spawn and lidar markers (default 0.178 m).
    pub fn robot_radius(mut self, r: f64) -> Self {
        if r.is_finite() && r > 0.0 {
            self.robot_radius = r;
        }
        self
    }

    /// Whether to draw the spawn pose (default yes).
    pub fn spawn(mut self, show: bool) -> Self {
        self.show_spawn = show;
        self
    }

    /// A trajectory to draw, coloured by time from purple (first pose) to yellow (last).
    pub fn trajectory(mut self, poses: &'a [Pose]) -> Self {
        self.trajectory = poses;
        self
    }

    /// Indices into the trajectory where the robot crashed: each gets a red cross, and the
    /// line is broken between a crash pose and the next pose (the reset).
    pub fn crashes(mut self, indices: &'a [usize]) -> Self {
        self.crashes = indices;
        self
    }

    /// More indices into the trajectory after which the line is broken, without a cross (a
    /// reset the crashes do not mark: a truncated episode, or a crash left unmarked in a
    /// decimated drive).
    pub fn breaks(mut self, indices: &'a [usize]) -> Self {
        self.breaks = indices;
        self
    }

    /// The lidar's rays at `pose` (its full scan faint, the observed beams bold), with the
    /// robot drawn there.
    pub fn lidar(mut self, pose: Pose, lidar: &Lidar) -> Self {
        let ranges = lidar.scan(self.world, pose);
        self.rays = Some(Rays {
            pose,
            angles: lidar.scan_angles().to_vec(),
            ranges,
            observed: lidar.observation_indices().to_vec(),
            max_range: lidar.max_range(),
        });
        self
    }

    /// The SVG document.
    #[must_use]
    pub fn to_svg(&self) -> String {
        let (w, h, body) = self.render(true);
        format!(
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif">
{body}</svg>
"#
        )
    }

    /// The picture's width and height in pixels and its elements (no `<svg>` wrapper).
    fn render(&self, with_title: bool) -> (f64, f64, String) {
        let [bx0, by0, bx1, by1] = self.world.bounds();
        let m = self.margin_m;
        let (x0, y1) = (bx0 - m, by1 + m);
        let s = self.px_per_m;
        let top = 28.0;
        let bottom = 44.0;
        let w = ((bx1 - bx0 + 2.0 * m) * s).ceil();
        let h = ((by1 - by0 + 2.0 * m) * s + top + bottom).ceil();
        let px = |x: f64| (x - x0) * s;
        let py = |y: f64| (y1 - y) * s + top;
        let pt = |x: f64, y: f64| format!("{:.2},{:.2}", px(x), py(y));

        let mut o = String::with_capacity(16 * 1024);
        let _ = writeln!(o, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
        if with_title {
            // A long title gets a smaller font so that it fits the width (about 0.55 em a
            // character), down to 8 px.
            let title = self.title_text();
            let chars = title.chars().count().max(1) as f64;
            let size = ((w - 16.0) / (0.55 * chars)).clamp(8.0, 15.0);
            let _ = writeln!(
                o,
                r##"<text x="8" y="19" font-size="{size:.1}" fill="#222">{}</text>"##,
                escape(&title)
            );
        }

        // Spawn region.
        if let Some(region) = self.world.spawn_region() {
            let style =
                r##"fill="#4a90d9" fill-opacity="0.12" stroke="#4a90d9" stroke-dasharray="6 4""##;
            match region.area {
                SpawnArea::Rect {
                    xmin,
                    ymin,
                    xmax,
                    ymax,
                } => {
                    let _ = writeln!(
                        o,
                        r#"<rect x="{:.2}" y="{:.2}" width="{:.2}" height="{:.2}" {style}/>"#,
                        px(xmin),
                        py(ymax),
                        (xmax - xmin) * s,
                        (ymax - ymin) * s
                    );
                }
                SpawnArea::Disc { cx, cy, r } => {
                    let _ = writeln!(
                        o,
                        r#"<circle cx="{:.2}" cy="{:.2}" r="{:.2}" {style}/>"#,
                        px(cx),
                        py(cy),
                        r * s
                    );
                }
            }
        }

        // Obstacles.
        let _ = writeln!(
            o,
            r##"<g fill="#4d4d4d" stroke="#262626" stroke-width="0.6">"##
        );
        for ob in self.world.obstacles() {
            let name = ob.id.to_string();
            match &ob.outline {
                Outline::Circle { center, radius } => {
                    let _ = writeln!(
                        o,
                        r#"<circle cx="{:.2}" cy="{:.2}" r="{:.2}"><title>{}</title></circle>"#,
                        px(center[0]),
                        py(center[1]),
                        radius * s,
                        escape(&name)
                    );
                }
                Outline::Polygon(points) => {
                    let pts: Vec<String> = points.iter().map(|p| pt(p[0], p[1])).collect();
                    let _ = writeln!(
                        o,
                        r#"<polygon points="{}"><title>{}</title></polygon>"#,
                        pts.join(" "),
                        escape(&name)
                    );
                }
            }
        }
        let _ = writeln!(o, "</g>");

        // Trajectory, in up to 128 colour bands, broken at crashes.
        let traj = self.trajectory;
        if traj.len() >= 2 {
            let n = traj.len();
            let bands = 128.min(n - 1);
            let mut is_crash = vec![false; n];
            for &c in self.crashes.iter().chain(self.breaks) {
                if c < n {
                    is_crash[c] = true;
                }
            }
            let _ = writeln!(
                o,
                r#"<g fill="none" stroke-width="2" stroke-linecap="round" stroke-linejoin="round">"#
            );
            for b in 0..bands {
                let (i0, i1) = (b * (n - 1) / bands, (b + 1) * (n - 1) / bands);
                let colour = viridis(b as f64 / (bands.max(2) - 1) as f64);
                let mut path = String::new();
                let mut pen_down = false;
                for i in i0..=i1 {
                    let p = traj[i];
                    let cmd = if pen_down { 'L' } else { 'M' };
                    let _ = write!(path, "{cmd}{} ", pt(p.x, p.y));
                    pen_down = !is_crash[i];
                }
                let _ = writeln!(o, r#"<path d="{}" stroke="{colour}"/>"#, path.trim_end());
            }
            let _ = writeln!(o, "</g>");
        }
        if !self.crashes.is_empty() {
            let k = 0.09 * s.clamp(40.0, 200.0) / s; // cross half-size, metres
            let _ = writeln!(
                o,
                r##"<g stroke="#d62728" stroke-width="2.5" stroke-linecap="round">"##
            );
            for &c in self.crashes {
                if let Some(p) = traj.get(c) {
                    let _ = writeln!(
                        o,
                        r#"<path d="M{} L{} M{} L{}"/>"#,
                        pt(p.x - k, p.y - k),
                        pt(p.x + k, p.y + k),
                        pt(p.x - k, p.y + k),
                        pt(p.x + k, p.y - k)
                    );
                }
            }
            let _ = writeln!(o, "</g>");
        }

        // Lidar rays.
        if let Some(r) = &self.rays {
            let p = r.pose;
            let _ = writeln!(o, r#"<g stroke-linecap="round">"#);
            for (i, (&a, &range)) in r.angles.iter().zip(&r.ranges).enumerate() {
                let d = if range.is_finite() {
                    range
                } else {
                    r.max_range
                };
                let (sa, ca) = (p.yaw + a).sin_cos();
                let (ex, ey) = (p.x + d * ca, p.y + d * sa);
                let observed = r.observed.contains(&i);
                let (stroke, width) = if observed {
                    ("#e6550d", 1.8)
                } else {
                    ("#fdae6b", 0.9)
                };
                let _ = writeln!(
                    o,
                    r#"<line x1="{:.2}" y1="{:.2}" x2="{:.2}" y2="{:.2}" stroke="{stroke}" stroke-width="{width}"><title>{:.1} deg: {:.4} m</title></line>"#,
                    px(p.x),
                    py(p.y),
                    px(ex),
                    py(ey),
                    a.to_degrees(),
                    range
                );
                if range.is_finite() && range < r.max_range {
                    let _ = writeln!(
                        o,
                        r#"<circle cx="{:.2}" cy="{:.2}" r="{}" fill="{stroke}"/>"#,
                        px(ex),
                        py(ey),
                        if observed { 3.0 } else { 2.0 }
                    );
                }
            }
            let _ = writeln!(o, "</g>");
            robot_marker(&mut o, p, self.robot_radius, s, &px, &py, "#e6550d");
        }

        if self.show_spawn {
            robot_marker(
                &mut o,
                self.world.spawn(),
                self.robot_radius,
                s,
                &px,
                &py,
                "#2ca02c",
            );
        }

        // Scale bar: the largest of 0.5, 1, 2, 5, 10 m that fits a fifth of the width.
        let span = bx1 - bx0 + 2.0 * m;
        let bar = [10.0, 5.0, 2.0, 1.0, 0.5]
            .into_iter()
            .find(|&b| b <= span / 5.0)
            .unwrap_or(0.5);
        let (sx, sy) = (12.0, h - 16.0);
        let _ = writeln!(
            o,
            r##"<g stroke="#222" stroke-width="2"><line x1="{sx}" y1="{sy}" x2="{:.2}" y2="{sy}"/><line x1="{sx}" y1="{:.1}" x2="{sx}" y2="{:.1}"/><line x1="{:.2}" y1="{:.1}" x2="{:.2}" y2="{:.1}"/></g>"##,
            sx + bar * s,
            sy - 5.0,
            sy + 5.0,
            sx + bar * s,
            sy - 5.0,
            sx + bar * s,
            sy + 5.0
        );
        let _ = writeln!(
            o,
            r##"<text x="{:.2}" y="{:.1}" font-size="12" fill="#222">{bar} m</text>"##,
            sx + bar * s + 6.0,
            sy + 4.0
        );
        if traj.len() >= 2 {
            // Time legend.
            let lx = (w - 200.0).max(sx + bar * s + 60.0);
            let _ = writeln!(
                o,
                r##"<defs><linearGradient id="time"><stop offset="0" stop-color="{}"/><stop offset="0.5" stop-color="{}"/><stop offset="1" stop-color="{}"/></linearGradient></defs><rect x="{lx:.1}" y="{:.1}" width="80" height="8" fill="url(#time)"/><text x="{:.1}" y="{:.1}" font-size="11" fill="#222">time, {} poses</text>"##,
                viridis(0.0),
                viridis(0.5),
                viridis(1.0),
                sy - 4.0,
                lx + 86.0,
                sy + 4.0,
                traj.len()
            );
        }
        (w, h, o)
    }

    fn title_text(&self) -> String {
        self.title
            .clone()
            .unwrap_or_else(|| self.world.name().to_owned())
    }

    /// Writes the SVG to `path` atomically (temporary file in the same directory, renamed).
    ///
    /// # Errors
    /// [`crate::Error::Io`] naming the file.
    pub fn write(&self, path: impl AsRef<Path>) -> Result<()> {
        crate::fsio::write_atomic(path, self.to_svg().as_bytes())
    }
}

/// Many pictures in one SVG: a grid of `columns` columns of square cells `cell_px` pixels wide,
/// each picture scaled to fit its cell (aspect kept, centred) below its title, drawn at a
/// fixed 14 px whatever the picture's scale.
///
/// ```
/// # use sim2d::{Picture, World};
/// # use sim2d::svg::contact_sheet;
/// let world = World::from_toml_str(
///     "name = \"wall\"\n[[box]]\ncx = 2.0\ncy = 0.0\nlength = 2.0\nthickness = 0.1\n",
///     "wall.toml",
/// )?;
/// let svg = contact_sheet(&[Picture::new(&world), Picture::new(&world)], 2, 300.0);
/// assert_eq!(svg.matches("<svg").count(), 3);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[must_use]
pub fn contact_sheet(pictures: &[Picture<'_>], columns: usize, cell_px: f64) -> String {
    let out = Vec::with_capacity(64 * 1024 * pictures.len().max(1));
    let mut sheet = ContactSheet::new(out, pictures.len(), columns, cell_px)
        .expect("writing to memory cannot fail");
    for picture in pictures {
        sheet.push(picture).expect("writing to memory cannot fail");
    }
    let out = sheet.finish().expect("writing to memory cannot fail");
    String::from_utf8(out).expect("the sheet is UTF-8")
}

/// [`contact_sheet`] written as it goes: the pictures pushed one at a time into `out`, so that
/// a sheet of many worlds never holds them all (the same bytes as [`contact_sheet`]).
#[derive(Debug)]
pub struct ContactSheet<W: std::io::Write> {
    out: W,
    columns: usize,
    cell: f64,
    next: usize,
}

impl<W: std::io::Write> ContactSheet<W> {
    /// A sheet of `count` pictures in `columns` columns of `cell_px` pixels (300 if not
    /// finite and > 0); writes its header.
    ///
    /// # Errors
    /// `out`'s.
    pub fn new(mut out: W, count: usize, columns: usize, cell_px: f64) -> std::io::Result<Self> {
        let columns = columns.max(1);
        let cell = if cell_px.is_finite() && cell_px > 0.0 {
            cell_px
        } else {
            300.0
        };
        let rows = count.div_ceil(columns).max(1);
        let (w, h) = (cell * columns as f64, cell * rows as f64);
        writeln!(
            out,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif">"#
        )?;
        writeln!(out, r#"<rect width="{w}" height="{h}" fill="white"/>"#)?;
        Ok(ContactSheet {
            out,
            columns,
            cell,
            next: 0,
        })
    }

    /// Draws the next picture in its cell.
    ///
    /// # Errors
    /// `out`'s.
    pub fn push(&mut self, picture: &Picture<'_>) -> std::io::Result<()> {
        let (cell, i, o) = (self.cell, self.next, &mut self.out);
        let (pw, ph, body) = picture.render(false);
        let (x, y) = (
            (i % self.columns) as f64 * cell,
            (i / self.columns) as f64 * cell,
        );
        writeln!(
            o,
            r##"<text x="{:.1}" y="{:.1}" font-size="14" fill="#222">{}</text>"##,
            x + 6.0,
            y + 18.0,
            escape(&picture.title_text())
        )?;
        writeln!(
            o,
            r#"<svg x="{x}" y="{:.1}" width="{cell}" height="{:.1}" viewBox="0 0 {pw} {ph}" preserveAspectRatio="xMidYMid meet">"#,
            y + 22.0,
            cell - 22.0
        )?;
        o.write_all(body.as_bytes())?;
        writeln!(o, "</svg>")?;
        writeln!(
            o,
            r##"<rect x="{x}" y="{y}" width="{cell}" height="{cell}" fill="none" stroke="#bbb"/>"##
        )?;
        self.next += 1;
        Ok(())
    }

    /// Closes the sheet and returns `out`.
    ///
    /// # Errors
    /// `out`'s.
    pub fn finish(mut self) -> std::io::Result<W> {
        self.out.write_all(b"</svg>\n")?;
        self.out.flush()?;
        Ok(self.out)
    }
}

/// A robot: a circle of its radius and an arrow along its heading.
fn robot_marker(
    o: &mut String,
    p: Pose,
    radius: f64,
    s: f64,
    px: &impl Fn(f64) -> f64,
    py: &impl Fn(f64) -> f64,
    colour: &str,
) {
    let (sy, cy) = p.yaw.sin_cos();
    let len = (2.2 * radius).max(0.3);
    let (tx, ty) = (p.x + len * cy, p.y + len * sy);
    // Arrow head: two short strokes back from the tip.
    let head = 0.35 * len;
    let back = |da: f64| {
        let (sa, ca) = (p.yaw + std::f64::consts::PI + da).sin_cos();
        (tx + head * ca, ty + head * sa)
    };
    let (l, r) = (back(0.45), back(-0.45));
    let _ = writeln!(
        o,
        r#"<g stroke="{colour}" stroke-width="2" fill="none" stroke-linecap="round"><circle cx="{:.2}" cy="{:.2}" r="{:.2}" fill="{colour}" fill-opacity="0.18"/><path d="M{:.2},{:.2} L{:.2},{:.2} M{:.2},{:.2} L{:.2},{:.2} L{:.2},{:.2}"/></g>"#,
        px(p.x),
        py(p.y),
        radius * s,
        px(p.x),
        py(p.y),
        px(tx),
        py(ty),
        px(l.0),
        py(l.1),
        px(tx),
        py(ty),
        px(r.0),
        py(r.1)
    );
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn viridis_ends() {
        assert_eq!(viridis(0.0), "#440154");
        assert_eq!(viridis(1.0), "#fde725");
        assert_eq!(viridis(7.0), "#fde725");
    }

    #[test]
    fn escape_xml() {
        assert_eq!(escape(r#"a<b>&"c""#), "a&lt;b&gt;&amp;&quot;c&quot;");
    }

    #[test]
    fn breaks_cut_the_line_without_a_cross() {
        let world = World::from_toml_str(
            "name = \"t\"\n[[circle]]\ncx = 5.0\ncy = 0.0\nr = 0.5\n",
            "t",
        )
        .unwrap();
        let path: Vec<Pose> = (0..4).map(|i| Pose::new(f64::from(i), 0.0, 0.0)).collect();
        let moves = |svg: &str| {
            svg.lines()
                .filter(|l| l.contains("stroke-width") || l.starts_with("<path d=\"M"))
                .map(|l| l.matches('M').count())
                .sum::<usize>()
        };
        let crosses = |svg: &str| svg.matches("#d62728").count();
        let plain = Picture::new(&world).trajectory(&path).to_svg();
        let broken = Picture::new(&world).trajectory(&path).breaks(&[1]).to_svg();
        let crashed = Picture::new(&world)
            .trajectory(&path)
            .crashes(&[1])
            .to_svg();
        assert_eq!(moves(&broken), moves(&plain) + 1);
        assert_eq!(crosses(&broken), crosses(&plain));
        assert!(crosses(&crashed) > crosses(&plain));
    }
}
