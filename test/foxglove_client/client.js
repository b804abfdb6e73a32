// A client of the Foxglove WebSocket protocol for ismc_controller's tests.
//
// It uses only third-party code: @foxglove/ws-protocol (the protocol), ws (the WebSocket),
// @foxglove/rosmsg (parses the ros2msg schemas the server advertises) and
// @foxglove/rosmsg2-serialization (decodes the CDR messages) - not the package's decoder.
//
//   node client.js URL [--subprotocol NAME[,NAME...]] [--timeout S] [--advance S]
//                [--topics-only --expect-channels N] [--expect-topics T1,T2,...]
//
// Connects (retrying until the server is up), lists the advertised channels with their
// schemas, subscribes to every channel, decodes each ros2msg message and stops once the
// odometry stamps have advanced by --advance seconds (or at --timeout). Prints one JSON
// object: the accepted subprotocol, the channels, and per topic the count, the number of
// messages that failed to decode, and the first and last decoded summaries.
'use strict';

const { FoxgloveClient } = require('@foxglove/ws-protocol');
const { parse } = require('@foxglove/rosmsg');
const { MessageReader } = require('@foxglove/rosmsg2-serialization');
const WebSocket = require('ws');

function options(argv) {
  const result = { url: argv[0], subprotocols: [FoxgloveClient.SUPPORTED_SUBPROTOCOL],
    timeout: 30, advance: 1.0, topicsOnly: false, expectChannels: 1, expectTopics: [] };
  for (let i = 1; i < argv.length; i += 1) {
    if (argv[i] === '--subprotocol') { result.subprotocols = argv[++i].split(','); }
    else if (argv[i] === '--timeout') { result.timeout = Number(argv[++i]); }
    else if (argv[i] === '--advance') { result.advance = Number(argv[++i]); }
    else if (argv[i] === '--topics-only') { result.topicsOnly = true; }
    else if (argv[i] === '--expect-channels') { result.expectChannels = Number(argv[++i]); }
    else if (argv[i] === '--expect-topics') { result.expectTopics = argv[++i].split(','); }
    else { throw new Error(`unknown option ${argv[i]}`); }
  }
  if (!result.url) { throw new Error('usage: node client.js URL [options]'); }
  return result;
}

function seconds(stamp) { return stamp.sec + stamp.nanosec * 1e-9; }

function summary(topic, message) {
  if (message.header && message.pose && message.pose.pose) {
    const p = message.pose.pose.position;
    return { stamp: seconds(message.header.stamp), x: p.x, y: p.y };
  }
  if (message.header && message.vector) {
    const v = message.vector;
    return { stamp: seconds(message.header.stamp), x: v.x, y: v.y, z: v.z };
  }
  if (message.header && message.twist) {
    return { stamp: seconds(message.header.stamp), v: message.twist.linear.x,
      w: message.twist.angular.z };
  }
  if (message.linear && message.angular) {
    return { v: message.linear.x, w: message.angular.z };
  }
  if (message.clock) { return { stamp: seconds(message.clock) }; }
  if (message.poses) { return { poses: message.poses.length }; }
  if (message.status) { return { statuses: message.status.length }; }
  return {};
}

const opts = options(process.argv.slice(2));
const started = Date.now();
const report = { url: opts.url, offered: opts.subprotocols, subprotocol: null, channels: [],
  topics: {}, errors: [], connect_attempts: 0 };
let finished = false;

function finish(code) {
  if (finished) { return; }
  finished = true;
  report.seconds = (Date.now() - started) / 1000;
  process.stdout.write(JSON.stringify(report) + '\n');
  process.exit(code);
}

setTimeout(() => { report.errors.push('timeout'); finish(0); }, opts.timeout * 1000);

function connect() {
  report.connect_attempts += 1;
  const ws = new WebSocket(opts.url, opts.subprotocols);
  let opened = false;
  ws.on('open', () => { opened = true; report.subprotocol = ws.protocol; });
  ws.on('unexpected-response', (request, response) => {
    report.errors.push(`refused: HTTP ${response.statusCode}`);
    finish(0);
  });
  ws.on('error', () => {
    if (!opened && !finished) { setTimeout(connect, 200); }
  });
  const client = new FoxgloveClient({ ws });
  const readers = new Map();
  const byId = new Map();
  const subscriptions = new Map();
  client.on('error', () => {});
  client.on('serverInfo', (info) => { report.server = { name: info.name,
    capabilities: info.capabilities }; });
  client.on('advertise', (channels) => {
    for (const channel of channels) {
      report.channels.push({ topic: channel.topic, encoding: channel.encoding,
        schemaName: channel.schemaName, schemaEncoding: channel.schemaEncoding });
      byId.set(channel.id, channel);
      report.topics[channel.topic] = { count: 0, undecoded: 0, first: null, last: null };
      if (channel.schemaEncoding === 'ros2msg' && channel.encoding === 'cdr') {
        try {
          readers.set(channel.id, new MessageReader(parse(channel.schema, { ros2: true })));
        } catch (error) {
          report.errors.push(`${channel.topic}: schema not parsed: ${error.message}`);
        }
      }
    }
    if (opts.topicsOnly) {
      if (report.channels.length >= opts.expectChannels) { finish(0); }
      return;
    }
    for (const channel of channels) { subscriptions.set(client.subscribe(channel.id), channel.id); }
  });
  client.on('message', ({ subscriptionId, data }) => {
    try {
      const channel = byId.get(subscriptions.get(subscriptionId));
      if (!channel) { report.errors.push(`message for unknown subscription ${subscriptionId}`); return; }
      const entry = report.topics[channel.topic];
      entry.count += 1;
      const reader = readers.get(channel.id);
      if (!reader) { return; }
      let message;
      try {
        message = reader.readMessage(new Uint8Array(data.buffer, data.byteOffset,
          data.byteLength));
      } catch (error) {
        entry.undecoded += 1;
        return;
      }
      const item = summary(channel.topic, message);
      if (entry.first === null) { entry.first = item; }
      entry.last = item;
      const odom = report.topics['/odom'];
      const scene = report.topics['/ismc/scene'];
      // Each expected topic decoded once too: a topic whose reader matched later than the
      // odometry's is waited for (bounded by --timeout), not judged empty.
      const expected = opts.expectTopics.every(
        (name) => report.topics[name] && report.topics[name].last !== null);
      if (odom && odom.first && odom.last && odom.last.stamp - odom.first.stamp >= opts.advance
          && (!scene || scene.count > 0) && expected) {
        finish(0);
      }
    } catch (error) {
      report.errors.push(`client: ${error.message}`);
    }
  });
  client.on('time', ({ timestamp }) => {
    report.time = report.time || { first: Number(timestamp) * 1e-9 };
    report.time.last = Number(timestamp) * 1e-9;
  });
}

connect();
