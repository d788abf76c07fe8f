#include "database.hpp"

#include <chrono>
#include <stdexcept>
#include <string>

namespace optrack::server::storage {

int64_t now_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

const char* to_string(Dialect dialect) {
  return dialect == Dialect::kPostgres ? "postgresql" : "sqlite";
}

bool is_postgres_url(std::string_view location) {
  return location.starts_with("postgresql://") || location.starts_with("postgres://");
}

std::string describe_location(std::string_view location) {
  if (!is_postgres_url(location)) return std::string(location);
  // scheme://user:password@host...: the password is what lies between the first ':' after
  // the scheme and the '@' of the authority.
  const size_t start = location.find("://") + 3;
  const size_t end = location.find_first_of("/?", start);
  const size_t at = location.rfind('@', end == std::string_view::npos ? location.size() : end);
  if (at == std::string_view::npos || at < start) return std::string(location);
  const size_t colon = location.find(':', start);
  if (colon == std::string_view::npos || colon > at) return std::string(location);
  return std::string(location.substr(0, colon + 1)) + "***" + std::string(location.substr(at));
}

Database::Database(DatabaseOptions options)
    : options_(std::move(options)),
      backend_(is_postgres_url(options_.path) ? internal::make_postgres_backend(options_)
                                              : internal::make_sqlite_backend(options_)),
      dialect_(backend_->dialect()) {}

Database::~Database() {
  // First the backend: its listener thread delivers to the subscribers below.
  backend_.reset();
}

Database::Lease::~Lease() {
  if (c_) db_->release(std::move(c_));
}

Database::Lease Database::acquire() {
  {
    std::lock_guard lock(mutex_);
    if (!idle_.empty()) {
      auto c = std::move(idle_.back());
      idle_.pop_back();
      return Lease(*this, std::move(c));
    }
  }
  return Lease(*this, backend_->open());
}

void Database::release(std::unique_ptr<Connection> c) {
  if (!c->reusable()) return;  // closed here
  std::lock_guard lock(mutex_);
  if (static_cast<int>(idle_.size()) < options_.pool_size) idle_.push_back(std::move(c));
}

namespace {
// The Databases this thread is writing to (a write inside one is refused: with group commit
// it would wait for itself, and on PostgreSQL it would be a second, independent transaction).
thread_local std::vector<const Database*> t_writing;
}  // namespace

void Database::write(const std::function<void(Connection&)>& fn) {
  write(fn, std::function<void(std::exception_ptr)>());
}

void Database::write(const std::function<void(Connection&)>& fn,
                     std::function<void(std::exception_ptr)> committed) {
  for (const Database* d : t_writing) {
    if (d == this) throw StorageError("a write transaction inside a write transaction");
  }
  t_writing.push_back(this);
  struct Done {
    ~Done() { t_writing.pop_back(); }
  } done;
  const auto pooled = [this](const std::function<void(Connection&)>& use) {
    auto c = acquire();
    use(*c);
  };
  if (committed) {
    backend_->write_then(fn, pooled, std::move(committed));
  } else {
    backend_->write(fn, pooled);
  }
}

int Database::schema_version() {
  auto c = acquire();
  return c->schema_version();
}

bool Database::reachable() {
  try {
    auto c = acquire();
    c->exec("SELECT 1");
    return true;
  } catch (const std::exception&) {
    return false;
  }
}

int Database::migrate(const std::vector<Migration>& migrations) {
  const int newest = migrations.empty() ? 0 : migrations.back().version;
  int current = schema_version();
  if (current > newest) {
    throw SchemaTooNew("database schema version " + std::to_string(current) +
                       " is newer than this binary's " + std::to_string(newest));
  }
  for (const auto& m : migrations) {
    if (m.version <= current) continue;
    write([&](Connection& c) {
      // Re-check under the lock: another process may have migrated meanwhile.
      c.lock("migrate");
      if (c.schema_version() >= m.version) return;
      c.exec(m.sql.c_str());
      c.set_schema_version(m.version);
    });
    current = m.version;
  }
  return current;
}

Database::Subscription Database::subscribe(const std::string& channel,
                                           std::function<void(const std::string&)> fn) {
  std::lock_guard lock(subscribers_mutex_);
  if (channel_.empty()) {
    backend_->listen(channel, [this](const std::string& payload) { deliver(payload); });
    channel_ = channel;
  } else if (channel != channel_) {
    throw std::logic_error("Database::subscribe: one channel per Database ('" + channel_ + "'), not '" +
                           channel + "'");
  }
  subscribers_.emplace_back(++next_subscriber_, std::move(fn));
  return Subscription(this, next_subscriber_);
}

void Database::deliver(const std::string& payload) {
  std::lock_guard lock(subscribers_mutex_);
  for (const auto& [id, fn] : subscribers_) fn(payload);
}

void Database::unsubscribe(uint64_t id) {
  std::lock_guard lock(subscribers_mutex_);
  std::erase_if(subscribers_, [id](const auto& s) { return s.first == id; });
}

void Database::Subscription::reset() {
  if (db_) std::exchange(db_, nullptr)->unsubscribe(id_);
}

}  // namespace optrack::server::storage
