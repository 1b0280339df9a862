# What the recorder counted on one topic.

string topic
# Message type, "pkg/msg/Name".
string type
# Messages received, of those durable in the bag (in a written chunk), and messages lost
# (gaps in the publishers' sequence numbers).
uint64 received
uint64 durable
uint64 seq_gaps
# Publishers matched on the topic.
uint32 publishers
