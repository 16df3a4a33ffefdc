use super::layout::*;
use super::png::*;
use super::text::*;
use super::*;
use ab_glyph::FontRef;
use tiny_skia::Pixmap;

/// Width, height and RGB of a PNG (opaque, so premultiplied RGBA is RGB).
fn decode(bytes: &[u8]) -> (u32, u32, Vec<u8>) {
    let p = Pixmap::decode_png(bytes).unwrap();
    let rgb = p
        .pixels()
        .iter()
        .flat_map(|c| [c.red(), c.green(), c.blue()])
        .collect();
    assert!(p.pixels().iter().all(|c| c.alpha() == 255), "the PNG is opaque");
    (p.width(), p.height(), rgb)
}

fn pixel(img: &(u32, u32, Vec<u8>), x: f64, y: f64) -> [u8; 3] {
    let k = ((y as usize) * img.0 as usize + x as usize) * 3;
    [img.2[k], img.2[k + 1], img.2[k + 2]]
}

/// A panel with fixed ranges [0, 10] × [0, 1] and a horizontal red line at y = 0.5.
fn one_line(alpha: f64) -> Figure {
    let red = Color::rgb(255, 0, 0);
    let line = Series::new(vec![(0.0, 0.5), (10.0, 0.5)], red)
        .width(3.0)
        .alpha(alpha);
    let mut panel = Panel::new("p")
        .xlabel("t [s]")
        .ylabel("x [m]")
        .x_range(0.0, 10.0)
        .y_range(0.0, 1.0);
    panel.no_grid = true;
    Figure::new("T").size(400, 300).panel(panel.series(line))
}

#[test]
fn png_decodes_to_the_size_with_the_line_where_it_was_drawn() {
    let fig = one_line(1.0);
    let img = decode(&fig.to_png().unwrap());
    assert_eq!((img.0, img.1), (400, 300));
    let (_, _, layouts) = layout(&fig);
    let l = &layouts[0];
    let (lx, ly) = l.px((5.0, 0.5));
    let (_, qy) = l.px((5.0, 0.75)); // a quarter of the range above the line: background
    assert_eq!(pixel(&img, lx, ly), [255, 0, 0]);
    assert_eq!(pixel(&img, lx, qy), [255, 255, 255]);
    // Just beyond the 3-px line (1.5 px half width + 0.5 px anti-aliasing): untouched.
    assert_eq!(pixel(&img, lx, ly + 2.5), [255, 255, 255]);
    // Somewhere the text and axes are dark: the left frame edge.
    assert!(pixel(&img, l.plot.x - 1.0, l.plot.y + l.plot.h / 2.0)[0] < 100);
}

#[test]
fn light_lines_blend_with_the_background_once() {
    let img = decode(&one_line(0.25).to_png().unwrap());
    let (_, _, layouts) = layout(&one_line(0.25));
    let (x, y) = layouts[0].px((5.0, 0.5));
    // 255 − 0.25·255 ≈ 191 in green and blue; red stays 255.
    assert_eq!(pixel(&img, x, y), [255, 191, 191]);
    // Where two segments meet, still one layer of paint.
    let fig = one_line(0.25);
    let mut fig2 = fig.clone();
    fig2.panels[0].series[0].points = vec![(0.0, 0.5), (5.0, 0.5), (10.0, 0.5)];
    assert_eq!(
        pixel(&decode(&fig2.to_png().unwrap()), x + 0.5, y),
        [255, 191, 191]
    );
}

#[test]
fn dashed_lines_have_gaps() {
    let mut fig = one_line(1.0);
    fig.panels[0].series[0].dashed = true;
    let img = decode(&fig.to_png().unwrap());
    let (_, _, layouts) = layout(&fig);
    let l = &layouts[0];
    let (_, y) = l.px((0.0, 0.5));
    let row: Vec<bool> = (l.plot.x as usize..(l.plot.x + l.plot.w) as usize)
        .map(|x| pixel(&img, x as f64, y) == [255, 0, 0])
        .collect();
    let on = row.iter().filter(|b| **b).count();
    let changes = row.windows(2).filter(|w| w[0] != w[1]).count();
    // Dash 18 px, gap 12 px: a bit under half the row is solid red (round caps eat gaps), many dashes.
    assert!(
        on > row.len() / 4 && on < row.len() * 3 / 4,
        "{on} of {}",
        row.len()
    );
    assert!(changes > 10, "{changes}");
}

#[test]
fn svg_has_the_polylines_ticks_and_labels() {
    let svg = Figure::new("Fig <3>")
        .panel(
            Panel::new("x")
                .series(
                    Series::new(vec![(0.0, 0.0), (1.0, 2.0)], palette(0))
                        .label("DS & DMP")
                        .alpha(0.3),
                )
                .series(Series::new(vec![(0.0, 1.0), (1.0, 1.0)], palette(1)).dashed())
                .vline(RefLine::new(0.5, Color::GREY).label("jump"))
                .y_range(0.0, 2.0),
        )
        .to_svg();
    assert!(svg.starts_with("<?xml") && svg.trim_end().ends_with("</svg>"));
    assert!(svg.contains("xmlns=\"http://www.w3.org/2000/svg\""));
    // Each line once in the plot, and the labelled ones again as their legend sample.
    for (c, n) in [(palette(0), 2), (palette(1), 1), (Color::GREY, 2)] {
        assert_eq!(
            svg.matches(&format!("stroke=\"{}\"", c.hex())).count(),
            n,
            "{c:?}"
        );
    }
    assert!(svg.contains("stroke-opacity=\"0.300\"") && svg.contains("stroke-dasharray"));
    assert!(svg.contains(">Fig &lt;3&gt;</text>") && svg.contains(">DS &amp; DMP</text>"));
    for tick in ["0.0", "0.5", "1.0", "1.5", "2.0"] {
        assert!(svg.contains(&format!(">{tick}</text>")), "tick {tick}");
    }
    // Every element opened is closed: as many `<` as `>` and balanced text tags.
    assert_eq!(svg.matches('<').count(), svg.matches('>').count());
    assert_eq!(svg.matches("<text").count(), svg.matches("</text>").count());
}

#[test]
fn nice_ticks_are_1_2_5_steps_covering_the_range() {
    assert_eq!(nice_ticks(0.0, 10.0, 5), vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
    assert_eq!(
        nice_ticks(-0.3, 0.3, 6),
        vec![-0.3, -0.2, -0.1, 0.0, 0.1, 0.2, 0.3]
    );
    assert_eq!(nice_ticks(1.0, 1.0, 5), vec![1.0]);
    assert!(nice_ticks(f64::NAN, 1.0, 5).is_empty() && nice_ticks(0.0, 1.0, 0).is_empty());
    for (lo, hi, n) in [
        (0.013, 0.981, 5),
        (-7.3e4, 2.1e5, 7),
        (3.2, 3.2001, 4),
        (-1.0, -0.5, 3),
    ] {
        let t = nice_ticks(lo, hi, n);
        let step = t[1] - t[0];
        let mant = step / 10f64.powf(step.log10().floor());
        assert!(
            [1.0, 2.0, 5.0].iter().any(|m| (mant - m).abs() < 1e-6),
            "{lo}..{hi}: step {step}"
        );
        assert!(t.len() >= 2 && t.len() <= n + 1, "{t:?}");
        assert!(
            t[0] >= lo - 1e-12 && t[0] - step < lo,
            "{t:?} starts late for {lo}"
        );
        assert!(
            *t.last().unwrap() <= hi + 1e-12 && t.last().unwrap() + step > hi,
            "{t:?} for {hi}"
        );
    }
    let tenth = Step { m: 1.0, e: -1 };
    assert_eq!(format_tick(0.30000000000000004, tenth, 1.0), "0.3");
    assert_eq!(format_tick(-1e-17, tenth, 1.0), "0.0");
    assert_eq!(format_tick(250.0, Step { m: 5.0, e: 1 }, 300.0), "250");
    assert_eq!(format_tick(1.25e7, Step { m: 5.0, e: 5 }, 2e7), "1.25e7");
    assert_eq!(format_tick(3.20005, Step { m: 5.0, e: -5 }, 3.2001), "3.20005");
}

#[test]
fn non_finite_and_empty_data_do_not_panic() {
    let bad = vec![
        (0.0, f64::NAN),
        (1.0, 1.0),
        (f64::INFINITY, 2.0),
        (2.0, 3.0),
        (3.0, 1e300),
        (4.0, -1e308),
    ];
    let fig = Figure::new("")
        .columns(3)
        .panel(Panel::new("nan").series(Series::new(bad, palette(2)).dashed().width(f64::NAN)))
        .panel(Panel::new("empty"))
        .panel(
            Panel::new("no points")
                .series(Series::new(Vec::new(), palette(3)))
                .x_range(1.0, 1.0),
        )
        .panel(
            Panel::new("")
                .vline(RefLine::new(f64::NAN, Color::BLACK))
                .y_range(f64::NAN, 0.0),
        )
        .size(0, 100_000);
    let img = decode(&fig.to_png().unwrap());
    assert_eq!((img.0, img.1), (64, 16384));
    let svg = fig.to_svg();
    assert!(!svg.contains("NaN") && !svg.contains("inf"));
    assert_eq!(
        Figure::new("none")
            .size(100, 80)
            .to_png()
            .map(|p| decode(&p).0)
            .unwrap(),
        100
    );
}

/// The bounding box `[x0, y0, x1, y1]` of the dark pixels of a `w`×`h` canvas.
fn ink(p: &Pixels) -> Option<[u32; 4]> {
    let w = p.pixmap.width();
    let mut b: Option<[u32; 4]> = None;
    for (i, c) in p.pixmap.pixels().iter().enumerate() {
        if c.red() < 128 {
            let (x, y) = (i as u32 % w, i as u32 / w);
            b = Some(match b {
                None => [x, y, x, y],
                Some([x0, y0, x1, y1]) => [x0.min(x), y0.min(y), x1.max(x), y1.max(y)],
            });
        }
    }
    b
}

#[test]
fn text_is_the_bundled_font_placed_as_measured_and_reads_upwards_when_vertical() {
    assert!(FontRef::try_from_slice(FONT_TTF).is_ok());
    let blank = |p: &mut Pixels| p.fill_rect(Rect::new(0.0, 0.0, 200.0, 200.0), Color::WHITE, 1.0);
    let style = TextStyle::new(2, Anchor::Start, Color::BLACK);
    let word = "Timing";
    let mut h = Pixels::new(200, 200).unwrap();
    blank(&mut h);
    h.text(20.0, 100.0, word, style);
    let [x0, y0, x1, y1] = ink(&h).expect("the text left ink");
    let width = text_width(word, 2);
    // Starts at the anchor, as wide as measured (within the side bearings), about the
    // capitals' height around the anchor's line.
    assert!((18..=23).contains(&x0), "starts at {x0}");
    assert!(((x1 - x0) as f64 - width).abs() < 4.0, "{x0}..{x1} for {width}");
    assert!(
        y0 < 100 && y1 > 100 && y1 - y0 < 2 * font_px(2) as u32,
        "{y0}..{y1}"
    );
    let mut v = Pixels::new(200, 200).unwrap();
    blank(&mut v);
    v.text(
        100.0,
        100.0,
        word,
        TextStyle {
            vertical: true,
            anchor: Anchor::Middle,
            ..style
        },
    );
    let [vx0, vy0, vx1, vy1] = ink(&v).expect("the vertical text left ink");
    // Rotated: tall and narrow, centred on the anchor; the first letter at the bottom.
    assert!(vy1 - vy0 > 3 * (vx1 - vx0), "{vx0}..{vx1} × {vy0}..{vy1}");
    assert!((vy0 as f64 + vy1 as f64) / 2.0 - 100.0 < 3.0 && (vx0..=vx1).contains(&100));
    // Upwards: a "T" has its bar on the left (a long column of ink) and its stem's
    // foot on the right (a short one).
    let mut t = Pixels::new(200, 200).unwrap();
    blank(&mut t);
    t.text(
        100.0,
        100.0,
        "T",
        TextStyle {
            vertical: true,
            anchor: Anchor::Middle,
            ..style
        },
    );
    let [tx0, ty0, tx1, ty1] = ink(&t).unwrap();
    let column = |x: u32| {
        (ty0..=ty1)
            .filter(|&y| t.pixmap.pixel(x, y).unwrap().red() < 128)
            .count()
    };
    assert!(
        column(tx0 + 1) > 3 * column(tx1 - 1),
        "bar {} foot {}",
        column(tx0 + 1),
        column(tx1 - 1)
    );
    // Wider text is measured wider; unknown glyphs still take room.
    assert!(text_width("Timing of the catch", 1) > text_width(word, 1));
    assert!(text_width("\u{e000}", 1) > 0.0);
}
