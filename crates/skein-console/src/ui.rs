//! Drawing the console: the swarm line, a row per drone, the events, the keys.

use ratatui::{
    Frame,
    layout::{Constraint, Layout},
    style::{Color, Modifier, Style},
    text::{Line, Span},
    widgets::{Block, Cell, Paragraph, Row, Table},
};
use skein_supervisor::{BatteryLevel, DroneState};

use crate::{
    keys::HELP,
    model::{Confirm, ConsoleState, DroneRow},
};

fn state_style(s: DroneState) -> Style {
    let c = match s {
        DroneState::Flying | DroneState::TakingOff => Color::Green,
        DroneState::Holding | DroneState::Landing => Color::Yellow,
        DroneState::EmergencyLanding | DroneState::Lost => Color::Red,
        DroneState::Stopped | DroneState::Landed => Color::Blue,
        DroneState::Preflight | DroneState::Armed => Color::Cyan,
    };
    Style::default().fg(c)
}

fn opt(v: Option<f64>, f: impl Fn(f64) -> String) -> String {
    v.map_or_else(|| "-".into(), f)
}

fn battery(r: &DroneRow) -> (String, Style) {
    let text = match r.battery {
        Some((v, Some(p))) => format!("{v:.2} V {p:.0}%"),
        Some((v, None)) => format!("{v:.2} V"),
        None => "-".into(),
    };
    let style = match r.battery_level {
        BatteryLevel::Critical => Style::default().fg(Color::Red).add_modifier(Modifier::BOLD),
        BatteryLevel::Warning => Style::default().fg(Color::Yellow),
        _ => Style::default(),
    };
    (text, style)
}

/// The swarm line's text.
pub fn swarm_line(s: &ConsoleState) -> String {
    let closest = s.swarm.closest.map_or_else(
        || "closest -".to_string(),
        |(i, j, d)| format!("closest {}-{} {d:.3} m (r_min {} m)", s.rows[i].name, s.rows[j].name, s.r_min_m),
    );
    format!(
        "skein · {} · round {} · t {:.1} s · {closest} · solve median {:.0} us p99 {:.0} us",
        s.title, s.swarm.round, s.swarm.t_s, s.swarm.solve_median_us, s.swarm.solve_p99_us
    )
}

fn drone_row(i: usize, r: &DroneRow, selected: bool) -> Row<'static> {
    let (bat, bat_style) = battery(r);
    let p = r.pos_world;
    let cells = vec![
        Cell::from(if selected { format!("> {}", r.name) } else { format!("  {}", r.name) }),
        Cell::from(format!("{} ({})", r.state.0, r.state.1)).style(state_style(r.state.0)),
        Cell::from(opt(p.map(|p| p.x), |v| format!("{v:6.2}"))),
        Cell::from(opt(p.map(|p| p.y), |v| format!("{v:6.2}"))),
        Cell::from(opt(p.map(|p| p.z), |v| format!("{v:6.2}"))),
        Cell::from(opt(r.plan_dist_m, |v| format!("{:4.0} mm", v * 1e3))),
        Cell::from(format!("{:3.0} Hz", r.mocap_rate_hz)),
        Cell::from(opt(r.mocap_age_s, |v| format!("{:4.0} ms", v * 1e3))),
        Cell::from(opt(r.link_quality_pct, |v| format!("{v:3.0}%"))),
        Cell::from(format!("{:4.1}%", r.link_loss_pct)),
        Cell::from(opt(r.rtt_ms, |v| format!("{v:5.1} ms"))),
        Cell::from(bat).style(bat_style),
        Cell::from(opt(r.solve_us, |v| format!("{v:5.0} us"))),
        Cell::from(if r.warnings > 0 { format!("{}", r.warnings) } else { String::new() })
            .style(Style::default().fg(Color::Yellow)),
    ];
    let row = Row::new(cells);
    if selected || i == usize::MAX { row.style(Style::default().add_modifier(Modifier::BOLD)) } else { row }
}

/// Draw `s` into `frame`.
pub fn draw(frame: &mut Frame<'_>, s: &ConsoleState) {
    let n = s.rows.len() as u16;
    let [top, table, events, keys] =
        Layout::vertical([Constraint::Length(1), Constraint::Length(n + 3), Constraint::Min(3), Constraint::Length(1)])
            .areas(frame.area());
    frame.render_widget(Paragraph::new(swarm_line(s)).style(Style::default().add_modifier(Modifier::BOLD)), top);
    let header = Row::new(vec![
        "drone", "state", "x", "y", "z", "plan", "mocap", "age", "link", "loss", "rtt", "battery", "solve", "warn",
    ])
    .style(Style::default().add_modifier(Modifier::UNDERLINED));
    let widths = [
        Constraint::Length(10),
        Constraint::Length(34),
        Constraint::Length(7),
        Constraint::Length(7),
        Constraint::Length(7),
        Constraint::Length(8),
        Constraint::Length(7),
        Constraint::Length(8),
        Constraint::Length(5),
        Constraint::Length(6),
        Constraint::Length(9),
        Constraint::Length(13),
        Constraint::Length(9),
        Constraint::Length(5),
    ];
    let rows: Vec<Row<'_>> = s.rows.iter().enumerate().map(|(i, r)| drone_row(i, r, i == s.selected)).collect();
    frame.render_widget(Table::new(rows, widths).header(header).block(Block::bordered().title(" drones ")), table);
    let shown = events.height.saturating_sub(2) as usize;
    let lines: Vec<Line<'_>> = s
        .events
        .entries()
        .take(shown)
        .map(|e| {
            let style = match e.level {
                crate::Level::Error => Style::default().fg(Color::Red),
                crate::Level::Warning => Style::default().fg(Color::Yellow),
                crate::Level::Info => Style::default(),
            };
            Line::from(Span::styled(e.line(s.t0_ns), style))
        })
        .collect();
    frame.render_widget(Paragraph::new(lines).block(Block::bordered().title(" events (newest first) ")), events);
    let bottom = match s.confirm {
        Some(Confirm::StopAll) => {
            "EMERGENCY STOP every drone (motors cut, they fall)? y to confirm, any other key cancels".to_string()
        }
        Some(Confirm::Stop(i)) => {
            format!("EMERGENCY STOP {} (motors cut, it falls)? y to confirm, any other key cancels", s.rows[i].name)
        }
        None if s.quitting => format!("quitting: landing every drone, the console closes once all are down · {HELP}"),
        None => HELP.to_string(),
    };
    let style = if s.confirm.is_some() {
        Style::default().fg(Color::Red).add_modifier(Modifier::BOLD)
    } else {
        Style::default()
    };
    frame.render_widget(Paragraph::new(bottom).style(style), keys);
}
