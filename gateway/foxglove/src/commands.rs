//! The command thread, and the SDK's callbacks that feed it. The callbacks run on the SDK's
//! tasks and must not block, so they only forward a parameter change or a message on
//! [`COMMAND_TOPIC`] to this thread; it passes each to the joint server's `Client` (the path
//! `serve`'s JSON commands take, with the same checks and refusals) and answers the client:
//! a command's reply as a status (info when accepted, error when refused), a parameter change
//! with the values in force.

use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender};

use canjoint_gateway::server::{Client, Command, Reply};
use foxglove::websocket::{
    AnyClient, ClientChannel, GetParametersResponder, Parameter, ParameterHandler, ServerListener,
    SetParametersResponder, Status,
};

use crate::params::command_for;
use crate::publish::Shared;

/// The topic a client publishes JSON commands on, as `serve` takes them on stdin.
pub const COMMAND_TOPIC: &str = "/canjoint/command";

/// The longest command read, bytes (as a line on `serve`'s stdin).
pub const MAX_COMMAND_BYTES: usize = 64 * 1024;

/// Why a client's command or parameter change is refused while commands are off.
pub const COMMANDS_OFF: &str =
    "commands from Foxglove are off: `gateway serve --foxglove-commands` turns them on";

/// What reaches the command thread.
pub enum Event {
    /// New parameter values from a client.
    Set(Vec<Parameter>, SetParametersResponder),
    /// A message on [`COMMAND_TOPIC`].
    Command(foxglove::websocket::Client, Vec<u8>),
    /// Stop the thread.
    Close,
}

/// The SDK's side: parameter requests and client messages, forwarded.
pub struct Callbacks {
    /// To the command thread.
    pub events: std::sync::Mutex<Sender<Event>>,
    /// The joints' settings, for parameter reads.
    pub shared: Arc<Shared>,
}

impl Callbacks {
    fn forward(&self, event: Event) {
        let events = self.events.lock().unwrap_or_else(|e| e.into_inner());
        if events.send(event).is_err() {
            tracing::debug!("foxglove: the command thread has ended");
        }
    }
}

impl ParameterHandler for Callbacks {
    fn get(
        &self,
        _client: AnyClient,
        names: Vec<String>,
        _request_id: Option<String>,
        responder: GetParametersResponder,
    ) {
        let all: Vec<Parameter> = self
            .shared
            .settings()
            .iter()
            .flat_map(|(&node, s)| s.parameters(node))
            .collect();
        responder.respond(
            all.into_iter()
                .filter(|p| names.is_empty() || names.contains(&p.name))
                .collect(),
        );
    }

    fn set(
        &self,
        _client: AnyClient,
        parameters: Vec<Parameter>,
        _request_id: Option<String>,
        responder: SetParametersResponder,
    ) {
        self.forward(Event::Set(parameters, responder));
    }
}

impl ServerListener for Callbacks {
    fn on_message_data(
        &self,
        client: foxglove::websocket::Client,
        channel: &ClientChannel,
        payload: &[u8],
    ) {
        if channel.topic != COMMAND_TOPIC {
            client.send_status(Status::warning(format!(
                "canjoint: `{}` is no command topic: commands go on {COMMAND_TOPIC}",
                channel.topic
            )));
            return;
        }
        self.forward(Event::Command(client, payload.to_vec()));
    }
}

/// The command thread's state.
pub struct Commands {
    /// The joint server.
    pub client: Client,
    /// The joints, in order.
    pub nodes: Vec<u8>,
    /// Whether clients may command (`--foxglove-commands`).
    pub enabled: bool,
    /// The joints' settings.
    pub shared: Arc<Shared>,
}

impl Commands {
    /// Handles events until [`Event::Close`] or every sender is gone.
    pub fn run(self, events: Receiver<Event>) {
        for event in events {
            match event {
                Event::Close => return,
                Event::Set(parameters, responder) => self.set(parameters, responder),
                Event::Command(client, payload) => {
                    let reply = self.command(&payload);
                    tracing::info!("foxglove command: {}", reply_text(&reply));
                    client.send_status(status_of(&reply));
                }
            }
        }
    }

    /// A command's reply: the server's, or why it never reached it.
    fn command(&self, payload: &[u8]) -> Reply {
        if payload.len() > MAX_COMMAND_BYTES {
            return Reply::error("?", format!("longer than {MAX_COMMAND_BYTES} bytes"));
        }
        let command = match std::str::from_utf8(payload)
            .map_err(|e| e.to_string())
            .and_then(|text| serde_json::from_str::<Command>(text).map_err(|e| e.to_string()))
        {
            Ok(command) => command,
            Err(e) => return Reply::error("?", e),
        };
        if !self.enabled {
            return Reply::error(command.name(), COMMANDS_OFF);
        }
        self.client
            .send(command)
            .unwrap_or_else(|gone| Reply::error("?", gone.to_string()))
    }

    /// Applies each new value through a `compensation` command; answers with the value each
    /// parameter has now (a refused one keeps its old value), and tells the client why.
    fn set(&self, parameters: Vec<Parameter>, responder: SetParametersResponder) {
        let client = responder.client();
        let mut in_force = Vec::new();
        for parameter in parameters {
            let reply = match command_for(&parameter, &self.nodes) {
                Err(why) => Reply::error("compensation", why),
                Ok(_) if !self.enabled => Reply::error("compensation", COMMANDS_OFF),
                Ok(command) => self
                    .client
                    .send(command)
                    .unwrap_or_else(|gone| Reply::error("?", gone.to_string())),
            };
            let text = format!(
                "{} = {}: {}",
                parameter.name,
                value_text(&parameter),
                reply_text(&reply)
            );
            tracing::info!("foxglove parameter {text}");
            if reply.is_ok() {
                client.send_info(text);
                in_force.push(parameter);
            } else {
                client.send_error(text);
                in_force.extend(self.current(&parameter.name));
            }
        }
        responder.respond(in_force);
    }

    /// The parameter `name`'s value in the last snapshot.
    fn current(&self, name: &str) -> Option<Parameter> {
        self.shared
            .settings()
            .iter()
            .flat_map(|(&node, s)| s.parameters(node))
            .find(|p| p.name == name)
    }
}

fn value_text(parameter: &Parameter) -> String {
    parameter
        .value
        .as_ref()
        .and_then(|v| serde_json::to_string(v).ok())
        .unwrap_or_else(|| "(none)".into())
}

/// A reply as `serve` prints it.
pub fn reply_text(reply: &Reply) -> String {
    serde_json::to_string(reply).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"))
}

/// A reply as a status: its JSON, info when accepted, error when refused.
pub fn status_of(reply: &Reply) -> Status {
    if reply.is_ok() {
        Status::info(reply_text(reply))
    } else {
        Status::error(reply_text(reply))
    }
}
